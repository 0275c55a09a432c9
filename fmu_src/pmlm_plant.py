"""PMLMPlant FMU: the permanent magnet linear motor, eq (1)-(6), integrated by the core's RK4.

A thin pythonfmu wrapper: it declares the DESIGN 6 variables and calls
``core.integrate`` / ``core.acceleration`` / ``core.friction_force`` /
``core.ripple_force`` / ``core.mass``. Each doStep of any length is split into
RK4 sub-steps no longer than ``h_int``. Outputs are the state at the current
communication point; ``y_ddot`` is evaluated with the current inputs.
"""

from __future__ import annotations

import math

from fmu_support import INPUT, OUTPUT, PARAMETER, REAL, Fmi2Slave, SlaveFailure, Var

from pmlm_model import core

_P = core.PlantParams()

#: Default maximum RK4 sub-step (s). core.integrate also caps the sub-step at
#: core.stable_substep (2.5/lambda of the regularised friction at rest, ~44 us
#: with Table 1 values), so the default sub-step is that cap. Its RK4 error in
#: closed loop is far below the coupling error (measured: same max |dy| against
#: the monolithic reference as with 10 us, at half the cost).
H_INT_DEFAULT = 5e-5

_PLANT_FIELDS = (
    "m", "dm_amp", "dm_freq", "R", "kf", "ke", "fv", "fs", "fc", "vs",
    "A1", "A2", "A3", "w", "v_eps",
)
_FRICTION = ("y_dot0", "fv", "fs", "fc", "vs", "v_eps")
_RIPPLE = ("y0", "A1", "A2", "A3", "w")
_MASS = ("m", "dm_amp", "dm_freq")


class PMLMPlant(Fmi2Slave):
    """Permanent magnet linear motor (Zhen et al. 2022, eq 1-6) with RK4 sub-stepping."""

    author = "pmlm_model"
    license = "MIT"

    VARIABLES = (
        Var("v", REAL, INPUT, 0.0, "V", "Coil voltage applied to the motor"),
        Var("F_ext", REAL, INPUT, 0.0, "N", "External disturbance force, positive along +y"),
        Var("y", REAL, OUTPUT, None, "m", "Carriage position", init_depends=("y0",)),
        Var("y_dot", REAL, OUTPUT, None, "m/s", "Carriage velocity", init_depends=("y_dot0",)),
        Var(
            "y_ddot", REAL, OUTPUT, None, "m/s2",
            "Carriage acceleration, eq (1), at the current state and inputs",
            depends=("v", "F_ext"),
        ),
        Var(
            "F_fric", REAL, OUTPUT, None, "N",
            "Stribeck friction force, eq (3) with viscous term outside sgn (corrected)",
            init_depends=_FRICTION,
        ),
        Var(
            "F_ripple", REAL, OUTPUT, None, "N", "Force ripple, eq (4)", init_depends=_RIPPLE
        ),
        Var(
            "m_actual", REAL, OUTPUT, None, "kg",
            "Actual moving mass m + dm_amp*sin(dm_freq*t)", min=0.0, init_depends=_MASS,
        ),
        Var("m", REAL, PARAMETER, _P.m, "kg", "Nominal moving mass (Table 1)", min=0.0),
        Var("dm_amp", REAL, PARAMETER, _P.dm_amp, "kg", "Amplitude of the mass variation dM(t)"),
        Var(
            "dm_freq", REAL, PARAMETER, _P.dm_freq, "rad/s",
            "Angular frequency of the mass variation dM(t)", min=0.0,
        ),
        Var("R", REAL, PARAMETER, _P.R, "Ohm", "Coil resistance", min=0.0),
        Var("kf", REAL, PARAMETER, _P.kf, "N/A", "Force constant", min=0.0),
        Var("ke", REAL, PARAMETER, _P.ke, "V.s/m", "Back-EMF constant", min=0.0),
        Var("fv", REAL, PARAMETER, _P.fv, "N.s/m", "Viscous friction coefficient", min=0.0),
        Var("fs", REAL, PARAMETER, _P.fs, "N", "Static (stiction) friction force", min=0.0),
        Var("fc", REAL, PARAMETER, _P.fc, "N", "Coulomb friction force", min=0.0),
        Var("vs", REAL, PARAMETER, _P.vs, "m/s", "Stribeck velocity", min=0.0),
        Var("A1", REAL, PARAMETER, _P.A1, "N", "Ripple amplitude of the fundamental"),
        Var("A2", REAL, PARAMETER, _P.A2, "N", "Ripple amplitude of the 3rd harmonic"),
        Var("A3", REAL, PARAMETER, _P.A3, "N", "Ripple amplitude of the 5th harmonic"),
        Var(
            "w", REAL, PARAMETER, _P.w, "rad/m",
            "Spatial frequency of the ripple (default: 30 mm magnetic pitch)", min=0.0,
        ),
        Var(
            "v_eps", REAL, PARAMETER, _P.v_eps, "m/s",
            "Regularisation velocity of sgn(y_dot) = tanh(y_dot/v_eps)", min=0.0,
        ),
        Var("y0", REAL, PARAMETER, 0.0, "m", "Initial position"),
        Var("y_dot0", REAL, PARAMETER, 0.0, "m/s", "Initial velocity"),
        Var(
            "h_int", REAL, PARAMETER, H_INT_DEFAULT, "s",
            "Maximum RK4 sub-step inside a doStep", min=0.0,
        ),
    )
    DEFAULT_EXPERIMENT = (0.0, 1.0, 1e-3)

    def _invalidate(self):
        self._p = None

    def _params(self) -> core.PlantParams:
        if self._p is None:
            v = self._val
            self._p = core.PlantParams(**{k: v[k] for k in _PLANT_FIELDS})
            h = v["h_int"]
            if not (math.isfinite(h) and h > 0.0):
                raise core.ParameterError("h_int", h, "a finite value > 0")
        return self._p

    def _state(self) -> tuple[float, float]:
        if not self._initialized:
            return self._val["y0"], self._val["y_dot0"]
        return self._y, self._y_dot

    def _initialize(self):
        p = self._params()
        core.mass(p, self._t)
        self._y = self._val["y0"]
        self._y_dot = self._val["y_dot0"]

    def _step(self, t, h):
        p = self._params()
        v = self._val
        y, y_dot = self._state()
        new = core.integrate(
            p, core.PlantState(t, y, y_dot), v["v"], v["F_ext"], h, v["h_int"]
        )
        if not (math.isfinite(new.y) and math.isfinite(new.y_dot)):
            raise SlaveFailure(
                f"the RK4 integration over [{t!r}, {t + h!r}] s gave a non-finite state "
                f"(y = {new.y!r} m, y_dot = {new.y_dot!r} m/s); reduce h_int"
            )
        self._y, self._y_dot = new.y, new.y_dot

    def _output(self, name):
        y, y_dot = self._state()
        if name == "y":
            return y
        if name == "y_dot":
            return y_dot
        p = self._params()
        if name == "y_ddot":
            return core.acceleration(p, self._t, y, y_dot, self._val["v"], self._val["F_ext"])
        if name == "F_fric":
            return core.friction_force(p, y_dot)
        if name == "F_ripple":
            return core.ripple_force(p, y)
        return core.mass(p, self._t)  # m_actual

    def _extra_state(self):
        if not self._initialized:
            return {}
        return {"y": self._y, "y_dot": self._y_dot}

    def _restore(self, extra):
        if self._initialized:
            self._y = float(extra["y"])
            self._y_dot = float(extra["y_dot"])
