"""Pure-Python core of the PMLM model: physics, state transformation, control.

Everything in this sub-package uses the standard library only (``math``), so it
can be bundled into the FMUs under a private name and run in any Python host.
Modules import each other relatively; nothing here keeps module-level mutable
state.
"""

from .controller import ControlOutput, control, h_stable, rho_bound
from .disturbance import PulseTrain
from .errors import BoundError, MassError, ParameterError, PMLMError
from .params import ControllerParams, PlantParams
from .plant import (
    PlantState,
    acceleration,
    friction_force,
    integrate,
    mass,
    ripple_force,
    rk4_step,
    stable_substep,
)
from .reference import Reference, ReferenceKind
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
    "MassError",
    "PMLMError",
    "ParameterError",
    "PlantParams",
    "PlantState",
    "PulseTrain",
    "Reference",
    "ReferenceKind",
    "accel_to_x",
    "accel_to_y",
    "acceleration",
    "control",
    "friction_force",
    "h_stable",
    "integrate",
    "mass",
    "rho_bound",
    "ripple_force",
    "rk4_step",
    "stable_substep",
    "stable_substep",
    "to_x",
    "to_y",
    "vel_to_x",
    "vel_to_y",
]
