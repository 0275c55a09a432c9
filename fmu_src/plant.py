"""PMLMPlant: the motor of pmlm_model.interfaces.plant, eq (1)-(6), for every FMU variant.

Behaviour only: the variables are the interface table; the equations are the core's
(``core.integrate_adaptive`` (RODAS3, ``integrator`` = 1) or ``core.integrate`` (RK4,
``integrator`` = 0), ``core.acceleration``, ``core.friction_force``,
``core.ripple_force``, ``core.mass``). The states (y, y_dot) start at (y0, y_dot0).

Co-simulation: each step integrates the states over [t, t + h] (``core.plant_step``);
RODAS3's first sub-step of a step is the one its previous step suggested (part of the
FMU state, so a rollback replays exactly). Outputs are the state at the current
communication point; ``y_ddot`` is evaluated with the current inputs. Input derivatives
(canInterpolateInputs): with rates of v and F_ext set for a step the inputs vary
linearly over it (``core.Ramp``), and the held inputs after the step are their values
at its end; without rates (the default, and after each step) the inputs are held.
Output derivatives (order 1): ``core.plant_rates`` at the current point (y's and
y_dot's alone: y_dot and ``core.acceleration``).

Model Exchange: the host's solver integrates the states; their derivatives are the
outputs y_dot and y_ddot (h_int, integrator and tolerance are checked but unused).
"""

from __future__ import annotations

import math
from dataclasses import fields

from model import Model, ShorterStep

from pmlm_model import core
from pmlm_model.interfaces import plant as interface
from pmlm_model.interfaces.var import OUTPUT, names

_PLANT_FIELDS = tuple(f.name for f in fields(core.PlantParams) if f.init)
_isfinite = math.isfinite

#: Each output of the interface table: (slave, y, y_dot) -> value at the current point.
_OUTPUTS = {
    "y": lambda s, y, y_dot: y,
    "y_dot": lambda s, y, y_dot: y_dot,
    "y_ddot": lambda s, y, y_dot: core.acceleration(s._params(), s._t, y, y_dot, s._val["v"],
                                                    s._val["F_ext"]),
    "F_fric": lambda s, y, y_dot: core.friction_force(s._params(), y_dot),
    "F_ripple": lambda s, y, y_dot: core.ripple_force(s._params(), y),
    "m_actual": lambda s, y, y_dot: core.mass(s._params(), s._t),
}
_BY_INDEX = tuple(_OUTPUTS[n] for n in names(interface.VARIABLES, OUTPUT))
_N_OUT = len(_BY_INDEX)
_I_Y, _I_Y_DOT = (names(interface.VARIABLES, OUTPUT).index(n) for n in ("y", "y_dot"))
#: Position of each output's rate in the tuple of core.plant_rates, in table order.
_RATES = ("y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual")
_RATE_INDEX = tuple(_RATES.index(n) for n in names(interface.VARIABLES, OUTPUT))
#: The outputs whose rates are the state's: (y_dot, y_ddot).
_STATE_RATES = frozenset(("y", "y_dot"))


class Plant(Model):
    """Permanent magnet linear motor, eq (1)-(6), with RODAS3 or RK4 sub-stepping."""

    INTERFACE = interface
    STATES = (("y", "y_dot"), ("y_dot", "y_ddot"))
    #: the scale of RODAS3's absolute tolerance (0.01 m, 1 m/s)
    NOMINALS = (0.01, 1.0)
    STATE_DEPENDS = {"y": ("y",), "y_dot": ("y_dot",), "y_ddot": ("y", "y_dot"),
                     "F_fric": ("y_dot",), "F_ripple": ("y",), "m_actual": ()}

    def _parameters(self) -> core.PlantParams:
        v = self._val
        p = core.PlantParams(**{k: v[k] for k in _PLANT_FIELDS})
        core.check_numerics(v["h_int"], v["integrator"], v["tolerance"])
        return p

    def _shorter_step_may_succeed(self, exc: Exception) -> bool:
        """The integrator gave up over this step (too many sub-steps, a non-finite state):
        a shorter communication step may pass. m(t) <= 0 or a bad parameter: no step can."""
        return isinstance(exc, (ShorterStep, core.IntegrationError))

    def _state_values(self):
        if not self._initialized:
            return [self._val["y0"], self._val["y_dot0"]]
        return self._x

    def _initialize(self):
        p = self._params()
        core.mass(p, self._t)
        self._x = [self._val["y0"], self._val["y_dot0"]]
        self._h_next = None

    def _step(self, t, h):
        p = self._po
        if p is None:
            p = self._params()
        v = self._val
        y, y_dot = self._state_values()
        der = self._der  # the rates of v and F_ext over this step (none: held)
        v_dot, F_dot = (der.get("v", 0.0), der.get("F_ext", 0.0)) if der else (0.0, 0.0)
        # the mass checked over the whole step first (refused whole, the state unchanged)
        y1, yd1, h_next = core.plant_step_values(p, t, y, y_dot, v["v"], v["F_ext"], h,
                                                 v["h_int"], v["integrator"],
                                                 v["tolerance"], self._h_next, v_dot, F_dot)
        if not (_isfinite(y1) and _isfinite(yd1)):
            name = "RODAS3" if v["integrator"] == core.RODAS3 else "RK4"
            raise ShorterStep(
                f"the {name} integration over [{t!r}, {t + h!r}] s gave a non-finite state "
                f"(y = {y1!r} m, y_dot = {yd1!r} m/s); reduce h_int"
            )
        self._x = [y1, yd1]
        if h_next is not None:
            self._h_next = h_next
        if v_dot != 0.0 or F_dot != 0.0:  # the inputs now: the ramp's end
            v["v"], v["F_ext"] = core.Ramp(t, v["v"], v["F_ext"], v_dot, F_dot).at(t + h)

    def _derivatives(self):
        y, y_dot = self._state_values()
        v = self._val
        return [y_dot, core.acceleration(self._params(), self._t, y, y_dot, v["v"],
                                         v["F_ext"])]

    def _output_rates_of(self, names):
        """Only y's and y_dot's (what a master passes on to the controller): y_dot and
        the acceleration, ``core.acceleration`` (bit for bit the ``a`` of
        ``core.plant_rates``); any other output: ``core.plant_rates``."""
        if not _STATE_RATES.issuperset(names):
            return super()._output_rates_of(names)
        y, y_dot = self._state_values()
        v = self._val
        a = core.acceleration(self._params(), self._t, y, y_dot, v["v"], v["F_ext"])
        return [y_dot if n == "y" else a for n in names]

    def _output_rates(self):
        y, y_dot = self._state_values()
        v = self._val
        rates = core.plant_rates(self._params(), self._t, y, y_dot, v["v"], v["F_ext"],
                                 self._rate("v"), self._rate("F_ext"))
        return tuple(rates[k] for k in _RATE_INDEX)

    def _fresh_outputs(self):
        # the state is known at once: what a master reads every step; the first read of
        # another output computes the rest (_compute_all)
        out = [None] * _N_OUT
        out[_I_Y], out[_I_Y_DOT] = self._state_values()
        return out

    def _compute_all(self):
        y, y_dot = self._state_values()
        return tuple(output(self, y, y_dot) for output in _BY_INDEX)

    def _extra_state(self):
        if not self._initialized:
            return {}
        y, y_dot = self._x
        return {"y": y, "y_dot": y_dot, "h_next": self._h_next}

    def _restore(self, extra):
        if self._initialized:
            x = [float(extra["y"]), float(extra["y_dot"])]
            if not all(map(_isfinite, x)):
                raise ValueError(f"its state (y, y_dot) = {x!r} is not finite")
            self._x = x
            h_next = extra.get("h_next")
            self._h_next = None if h_next is None else float(h_next)
