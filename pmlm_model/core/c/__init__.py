"""C twins of the core functions the FMUs call: one .c + .h per core module.

Each C function has the name of its Python twin (``pmlm_`` + the name) and does the same
floating-point operations in the same order, so that a build without value-changing
optimisations (``CFLAGS``) gives bit for bit the core's numbers; the Python core stays
the one place where an equation is designed and documented. Errors are a ``pmlm_status``
with the core's message text (errors.h). ``TWINS`` maps each core function (module and
qualified name) to its C symbol; ``UNTWINNED`` names what an FMU reaches in the core that
has no C twin, and why. tests/test_core_twins.py holds both to the core.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The twins' C sources, in dependency order.
SOURCES = tuple(HERE / f"{m}.c" for m in (
    "errors", "params", "plant", "transform", "controller", "trajectory", "disturbance",
    "integrator"))
#: Flags that keep every operation as written: no contraction to FMA, no fast math.
CFLAGS = ("-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math")

#: Core function (module.qualname) -> its C twin.
TWINS: dict[str, str] = {
    "errors.ParameterError.__init__": "pmlm_parameter_error",
    "errors.MassError.__init__": "pmlm_mass_error",
    "errors.BoundError.__init__": "pmlm_bound_error",
    "params._check": "pmlm_plant_params_check",
    "params.PlantParams.__post_init__": "pmlm_plant_params_check",
    "params.ControllerParams.__post_init__": "pmlm_controller_params_check",
    "params.ControllerParams.L": "pmlm_controller_params_L",
    "plant.Ramp.at": "pmlm_ramp_at",
    "plant.Ramp.accel_rate": "pmlm_ramp_accel_rate",
    "plant.ramp": "pmlm_ramp",
    "plant._mass_at": "pmlm_mass_at",
    "plant.mass": "pmlm_mass",
    "plant.check_mass": "pmlm_check_mass",
    "plant.friction_force": "pmlm_friction_force",
    "plant.ripple_force": "pmlm_ripple_force",
    "plant.acceleration": "pmlm_acceleration",
    "plant.acceleration_partials": "pmlm_acceleration_partials",
    "plant.force_slopes": "pmlm_force_slopes",
    "plant.plant_rates": "pmlm_plant_rates",
    "plant.rk4_step": "pmlm_rk4_step",
    "plant.stable_substep": "pmlm_stable_substep",
    "plant.integrate": "pmlm_integrate",
    "transform.to_x": "pmlm_to_x",
    "transform.to_y": "pmlm_to_y",
    "transform.vel_to_x": "pmlm_vel_to_x",
    "transform.vel_to_y": "pmlm_vel_to_y",
    "transform.accel_to_x": "pmlm_accel_to_x",
    "transform.accel_to_y": "pmlm_accel_to_y",
    "controller.rho_bound": "pmlm_rho_bound",
    "controller.inertia": "pmlm_inertia",
    "controller.damping": "pmlm_damping",
    "controller.h_stable": "pmlm_h_stable",
    "controller._h_stable_rate": "pmlm_h_stable_rate",
    "controller.control": "pmlm_control",
    "controller.control_rates": "pmlm_control_rates",
    "trajectory.Trajectory.__post_init__": "pmlm_trajectory_check",
    "trajectory.Trajectory.evaluate": "pmlm_trajectory_evaluate",
    "trajectory.Trajectory.breakpoints": "pmlm_trajectory_breakpoints",
    "disturbance.PulseTrain.__post_init__": "pmlm_pulse_train_check",
    "disturbance.PulseTrain.force": "pmlm_pulse_train_force",
    "disturbance.PulseTrain.breakpoints": "pmlm_pulse_train_breakpoints",
    "integrator._stages": "pmlm_stages",
    "integrator.rodas3_step": "pmlm_rodas3_step",
    "integrator._check": "pmlm_check_all",
    "integrator._check_all": "pmlm_check_all",
    "integrator._with_rates": "pmlm_adaptive",
    "integrator._adaptive": "pmlm_adaptive",
    "integrator.integrate_adaptive": "pmlm_integrate_adaptive",
    "integrator.check_numerics": "pmlm_check_numerics",
    "integrator.plant_step_values": "pmlm_plant_step_values",
    "integrator.plant_step": "pmlm_plant_step_values",
}

#: Core functions an FMU reaches that have no C twin, with the reason.
UNTWINNED: dict[str, str] = {
    "disturbance.parse_times": "text parsing of the start_times string parameter: Python's "
    "float() syntax, for a native front end to mirror (the twins take the numbers)",
    "params.PlantParams.replace": "dataclasses.replace: a copy with fields changed",
    "params.ControllerParams.replace": "dataclasses.replace: a copy with fields changed",
}


def build_library(out: Path, cc: str = "cc", extra: tuple[str, ...] = ()) -> Path:
    """Compile the twins (and ``extra`` sources or flags) into the shared library ``out``
    with ``cc`` and ``CFLAGS``; raise subprocess.CalledProcessError on a failed build."""
    cmd = [cc, *CFLAGS, "-fPIC", "-shared", "-I", str(HERE), *map(str, SOURCES), *extra,
           "-o", str(out), "-lm"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return out
