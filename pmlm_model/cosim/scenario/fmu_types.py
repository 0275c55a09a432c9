"""The four FMU types and their variables, derived from pmlm_model.interfaces.

Parameter names are the core's field names (plus the plant's ``y0``, ``y_dot0``,
``h_int``), so one scenario file configures both the FMUs and the monolithic
reference. This lets a scenario be validated before any FMU is built.
"""

from __future__ import annotations

from dataclasses import dataclass

from ... import interfaces


@dataclass(frozen=True)
class FmuType:
    """Inputs, outputs and parameters (name -> python type) of one FMU type."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: dict[str, type]


PLANT = interfaces.plant.MODEL_NAME
CONTROLLER = interfaces.controller.MODEL_NAME
TRAJECTORY = interfaces.trajectory.MODEL_NAME
DISTURBANCE = interfaces.disturbance.MODEL_NAME

FMU_TYPES: dict[str, FmuType] = {
    name: FmuType(name, interfaces.inputs(name), interfaces.outputs(name),
                  interfaces.parameters(name))
    for name in interfaces.INTERFACES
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
UNITS: dict[str, str] = interfaces.output_units()
