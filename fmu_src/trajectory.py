"""Trajectory FMU: the reference y_ref(t) with its derivatives, via ``core.Reference``.

Outputs are the reference at the FMU's current time (the start time after
initialisation, then each communication point).
"""

from __future__ import annotations

from fmu_support import INTEGER, OUTPUT, PARAMETER, REAL, Fmi2Slave, Var

from pmlm_model import core

_R = core.Reference()
_FIELDS = ("kind", "amplitude", "omega", "offset", "t0", "rise_time")
_INDEX = {"y_ref": 0, "y_ref_dot": 1, "y_ref_ddot": 2}


class Trajectory(Fmi2Slave):
    """Reference trajectory (step, sine or C2 smooth step) for the PMLM controller."""

    author = "pmlm_model"
    license = "MIT"

    VARIABLES = (
        Var("y_ref", REAL, OUTPUT, None, "m", "Reference position at the current time"),
        Var("y_ref_dot", REAL, OUTPUT, None, "m/s", "Reference velocity at the current time"),
        Var("y_ref_ddot", REAL, OUTPUT, None, "m/s2",
            "Reference acceleration at the current time"),
        Var("kind", INTEGER, PARAMETER, int(_R.kind), None,
            "0 step, 1 sine, 2 smooth (quintic, C2) step", min=0, max=2),
        Var("amplitude", REAL, PARAMETER, _R.amplitude, "m", "Step height or sine amplitude"),
        Var("omega", REAL, PARAMETER, _R.omega, "rad/s", "Angular frequency of the sine"),
        Var("offset", REAL, PARAMETER, _R.offset, "m", "Value before t0 (and sine centre)"),
        Var("t0", REAL, PARAMETER, _R.t0, "s", "Start time of the step / sine"),
        Var("rise_time", REAL, PARAMETER, _R.rise_time, "s", "Rise time of the smooth step",
            min=0.0),
    )
    DEFAULT_EXPERIMENT = (0.0, 10.0, 1e-3)

    def _invalidate(self):
        self._ref = None
        self._cache_t = None

    def _reference(self) -> core.Reference:
        if self._ref is None:
            self._ref = core.Reference(**{k: self._val[k] for k in _FIELDS})
        return self._ref

    def _initialize(self):
        self._reference()

    def _output(self, name):
        if self._cache_t != self._t:
            self._cache = self._reference().evaluate(self._t)
            self._cache_t = self._t
        return self._cache[_INDEX[name]]
