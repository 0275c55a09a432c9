"""Pure-Python core of the PMLM model: physics, state transformation, control.

Everything in this sub-package uses the standard library only (``math``), so it
can be bundled into the FMUs under a private name and run in any Python host.
Modules import each other relatively; nothing here keeps module-level mutable
state.
"""

from .controller import ControlOutput, control, control_rates, h_stable, rho_bound
from .disturbance import PulseTrain
from .errors import BoundError, MassError, ParameterError, PMLMError
from .integrator import (
    RK4,
    RODAS3,
    IntegrationError,
    StepStats,
    check_numerics,
    integrate_adaptive,
    plant_step,
    plant_step_values,
    rodas3_step,
)
from .params import ControllerParams, PlantParams
from .plant import (
    PlantState,
    Ramp,
    acceleration,
    acceleration_partials,
    check_mass,
    force_slopes,
    friction_force,
    integrate,
    mass,
    plant_rates,
    ramp,
    ripple_force,
    rk4_step,
    stable_substep,
)
from .trajectory import Trajectory, TrajectoryKind
from .transform import (
    accel_to_x,
    accel_to_y,
    to_x,
    to_y,
    vel_to_x,
    vel_to_y,
)

__all__ = [
    "BoundError",
    "ControlOutput",
    "ControllerParams",
    "IntegrationError",
    "MassError",
    "PMLMError",
    "ParameterError",
    "PlantParams",
    "PlantState",
    "PulseTrain",
    "Ramp",
    "RK4",
    "RODAS3",
    "Trajectory",
    "TrajectoryKind",
    "StepStats",
    "accel_to_x",
    "accel_to_y",
    "acceleration",
    "acceleration_partials",
    "check_mass",
    "check_numerics",
    "control",
    "control_rates",
    "force_slopes",
    "friction_force",
    "h_stable",
    "integrate",
    "integrate_adaptive",
    "mass",
    "plant_rates",
    "plant_step",
    "plant_step_values",
    "ramp",
    "rho_bound",
    "ripple_force",
    "rk4_step",
    "rodas3_step",
    "stable_substep",
    "to_x",
    "to_y",
    "vel_to_x",
    "vel_to_y",
]
