"""Trajectory FMU: the reference of pmlm_model.interfaces.trajectory via ``core.Trajectory``.

Behaviour only. Outputs are the reference at the FMU's current time (the start
time after initialisation, then each communication point).
"""

from __future__ import annotations

from dataclasses import fields

from fmu_support import Fmi2Slave

from pmlm_model import core
from pmlm_model.interfaces import trajectory as interface

_FIELDS = tuple(f.name for f in fields(core.Trajectory) if f.init)


class Trajectory(Fmi2Slave):
    """Reference trajectory (step, sine or C2 smooth step), eq (44)-(45)."""

    INTERFACE = interface

    def _parameters(self) -> core.Trajectory:
        return core.Trajectory(**{k: self._val[k] for k in _FIELDS})

    def _initialize(self):
        self._params()

    def _compute_all(self):
        # y_ref, y_ref_dot, y_ref_ddot (the interface's output order)
        return self._params().evaluate(self._t)
