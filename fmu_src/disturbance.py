"""Disturbance: the pulse train of pmlm_model.interfaces.disturbance via ``core.PulseTrain``.

Behaviour only. The output is the force at the FMU's current time. Each pulse's start
and end (t_i, t_i + width), where the force or its slope jumps
(``core.PulseTrain.breakpoints``), is a time event of Model Exchange.
"""

from __future__ import annotations

from model import Model, next_breakpoint

from pmlm_model import core
from pmlm_model.interfaces import disturbance as interface


class Disturbance(Model):
    """External disturbance force on the carriage: a train of force pulses."""

    INTERFACE = interface

    def _parameters(self) -> core.PulseTrain:
        v = self._val
        return core.PulseTrain(
            start_times=core.disturbance.parse_times(v["start_times"]),
            width=v["width"],
            amplitude=v["amplitude"],
            alternate=bool(v["alternate"]),
            shape=int(v["shape"]),
        )

    def _compute_all(self):
        return (self._params().force(self._t),)

    def _next_event(self, t):
        return next_breakpoint(self._params().breakpoints(), t)
