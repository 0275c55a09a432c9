"""Trajectory: the reference of pmlm_model.interfaces.trajectory via ``core.Trajectory``.

Behaviour only. The outputs are the reference at the FMU's current time (co-simulation:
the start time after initialisation, then each communication point; Model Exchange:
the host's time). Its breakpoints (``core.Trajectory.breakpoints``), where the
reference or a derivative jumps, are the time events of Model Exchange.
"""

from __future__ import annotations

from dataclasses import fields

from model import Model, next_breakpoint

from pmlm_model import core
from pmlm_model.interfaces import trajectory as interface

_FIELDS = tuple(f.name for f in fields(core.Trajectory) if f.init)


class Trajectory(Model):
    """Reference trajectory (step, sine or C2 smooth step), eq (44)-(45)."""

    INTERFACE = interface

    def _parameters(self) -> core.Trajectory:
        return core.Trajectory(**{k: self._val[k] for k in _FIELDS})

    def _compute_all(self):
        # y_ref, y_ref_dot, y_ref_ddot (the interface's output order)
        return self._params().evaluate(self._t)

    def _next_event(self, t):
        return next_breakpoint(self._params().breakpoints(), t)
