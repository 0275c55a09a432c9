"""The four FMU types and their variables (DESIGN 6), derived from the core's dataclasses.

Parameter names are the core's field names (plus the plant's ``y0``, ``y_dot0``,
``h_int``), so one scenario file configures both the FMUs and the monolithic
reference. This lets a scenario be validated before any FMU is built.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from ..core import ControllerParams, PlantParams, PulseTrain, Reference
from ..monolithic import UNITS as _MONO_UNITS


@dataclass(frozen=True)
class FmuType:
    """Inputs, outputs and parameters (name -> python type) of one FMU type."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: dict[str, type]


def _params(cls: type) -> dict[str, type]:
    out: dict[str, type] = {}
    obj = cls()
    for f in fields(cls):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        if isinstance(value, bool):
            out[f.name] = bool
        elif isinstance(value, int):
            out[f.name] = int
        elif isinstance(value, tuple):
            out[f.name] = str
        else:
            out[f.name] = float
    return out


PLANT = "PMLMPlant"
CONTROLLER = "RobustBoundedController"
TRAJECTORY = "Trajectory"
DISTURBANCE = "Disturbance"

FMU_TYPES: dict[str, FmuType] = {
    PLANT: FmuType(
        PLANT, ("v", "F_ext"), ("y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual"),
        {**_params(PlantParams), "y0": float, "y_dot0": float, "h_int": float},
    ),
    CONTROLLER: FmuType(
        CONTROLLER, ("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot"),
        ("v", "e", "x", "x_ref", "rho", "h_stable"), _params(ControllerParams),
    ),
    TRAJECTORY: FmuType(TRAJECTORY, (), ("y_ref", "y_ref_dot", "y_ref_ddot"), _params(Reference)),
    DISTURBANCE: FmuType(DISTURBANCE, (), ("F_ext",), _params(PulseTrain)),
}

#: The standard closed loop: (source type, output) -> (destination type, input).
STANDARD_LOOP: tuple[tuple[str, str, str, str], ...] = (
    (TRAJECTORY, "y_ref", CONTROLLER, "y_ref"),
    (TRAJECTORY, "y_ref_dot", CONTROLLER, "y_ref_dot"),
    (TRAJECTORY, "y_ref_ddot", CONTROLLER, "y_ref_ddot"),
    (PLANT, "y", CONTROLLER, "y"),
    (PLANT, "y_dot", CONTROLLER, "y_dot"),
    (CONTROLLER, "v", PLANT, "v"),
    (DISTURBANCE, "F_ext", PLANT, "F_ext"),
)

#: Units of the FMU outputs, as the built modelDescriptions declare them.
UNITS: dict[str, str] = _MONO_UNITS
