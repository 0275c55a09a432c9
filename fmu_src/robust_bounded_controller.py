"""RobustBoundedController FMU: the robust bounded control law, eq (25), via ``core.control``.

Direct feedthrough: the outputs are a function of the current inputs, computed
lazily (and cached per input tuple) whenever an output is read, so after
setReal of the inputs at time t a getReal(v) before doStep already reflects
them, as a Gauss-Seidel master needs. doStep only advances time and warns
(fmi2Warning, once per crossing) when the communication step exceeds the
sampled-data stability limit ``h_stable`` (DESIGN 5).
"""

from __future__ import annotations

from fmu_support import BOOLEAN, INPUT, OUTPUT, PARAMETER, REAL, Fmi2Slave, Var

from pmlm_model import core

_C = core.ControllerParams()

_INPUTS = ("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot")
_PARAM_FIELDS = (
    "constrained", "y_min", "y_max", "Kp", "Kv", "S", "gamma", "m_n", "R_n", "kf_n",
    "ke_n", "fv_n", "fs_n", "fc_n", "vs_n", "A1_n", "A2_n", "A3_n", "w_n", "v_eps_n",
    "dM_max", "F_max", "v_max",
)
_OUT_INDEX = {"v": 0, "e": 2, "x": 3, "x_ref": 4, "rho": 5, "h_stable": 6}


def _nominal(name: str, unit: str, what: str, minimum: float | None = 0.0) -> Var:
    return Var(name, REAL, PARAMETER, getattr(_C, name), unit, f"Nominal {what}", min=minimum)


class RobustBoundedController(Fmi2Slave):
    """Robust bounded controller of Zhen et al. 2022, eq (25), with the tan state transformation."""

    author = "pmlm_model"
    license = "MIT"

    VARIABLES = (
        Var("y", REAL, INPUT, 0.0, "m", "Measured position"),
        Var("y_dot", REAL, INPUT, 0.0, "m/s", "Measured velocity"),
        Var("y_ref", REAL, INPUT, 0.0, "m", "Reference position"),
        Var("y_ref_dot", REAL, INPUT, 0.0, "m/s", "Reference velocity"),
        Var("y_ref_ddot", REAL, INPUT, 0.0, "m/s2", "Reference acceleration"),
        Var("v", REAL, OUTPUT, None, "V",
            "Control voltage, eq (25), limited to +-v_max if v_max > 0", depends=_INPUTS),
        Var("e", REAL, OUTPUT, None, "m", "Tracking error y - y_ref", depends=("y", "y_ref")),
        Var("x", REAL, OUTPUT, None, "1",
            "Transformed position, eq (8) (= y in m when constrained is false)", depends=("y",)),
        Var("x_ref", REAL, OUTPUT, None, "1",
            "Transformed reference, eq (9) (= y_ref in m when constrained is false)",
            depends=("y_ref",)),
        Var("rho", REAL, OUTPUT, None, "V", "Uncertainty bound rho of eq (22)", min=0.0,
            depends=_INPUTS),
        Var("h_stable", REAL, OUTPUT, None, "s",
            "Largest stable zero-order-hold communication step at this state (DESIGN 5)",
            min=0.0, depends=_INPUTS),
        Var("constrained", BOOLEAN, PARAMETER, _C.constrained, None,
            "True: with the inequality-constraint transformation; false: the paper's baseline"),
        Var("y_min", REAL, PARAMETER, _C.y_min, "m", "Lower position bound"),
        Var("y_max", REAL, PARAMETER, _C.y_max, "m", "Upper position bound (> y_min)"),
        Var("Kp", REAL, PARAMETER, _C.Kp, None, "Proportional gain Kp, eq (25)", min=0.0),
        Var("Kv", REAL, PARAMETER, _C.Kv, None, "Derivative gain Kv, eq (25)", min=0.0),
        Var("S", REAL, PARAMETER, _C.S, "1/s", "Sliding-surface slope S, eq (25)", min=0.0),
        Var("gamma", REAL, PARAMETER, _C.gamma, None, "Robust gain gamma, eq (25)", min=0.0),
        _nominal("m_n", "kg", "moving mass"),
        _nominal("R_n", "Ohm", "coil resistance"),
        _nominal("kf_n", "N/A", "force constant"),
        _nominal("ke_n", "V.s/m", "back-EMF constant"),
        _nominal("fv_n", "N.s/m", "viscous friction coefficient"),
        _nominal("fs_n", "N", "static friction force"),
        _nominal("fc_n", "N", "Coulomb friction force"),
        _nominal("vs_n", "m/s", "Stribeck velocity"),
        _nominal("A1_n", "N", "ripple amplitude (fundamental)", None),
        _nominal("A2_n", "N", "ripple amplitude (3rd harmonic)", None),
        _nominal("A3_n", "N", "ripple amplitude (5th harmonic)", None),
        _nominal("w_n", "rad/m", "ripple spatial frequency"),
        _nominal("v_eps_n", "m/s", "sgn regularisation velocity"),
        Var("dM_max", REAL, PARAMETER, _C.dM_max, "kg", "Bound on the mass uncertainty used in rho",
            min=0.0),
        Var("F_max", REAL, PARAMETER, _C.F_max, "N",
            "Bound on the unmodelled force used in rho", min=0.0),
        Var("v_max", REAL, PARAMETER, _C.v_max, "V",
            "Voltage limit (0 = no limit, as in the paper)", min=0.0),
    )
    DEFAULT_EXPERIMENT = (0.0, 1.0, 1e-4)

    def _invalidate(self):
        self._cp = None
        self._key = None
        self._out = None

    def _inputs_changed(self):
        self._key = None

    def _params(self) -> core.ControllerParams:
        if self._cp is None:
            v = self._val
            self._cp = core.ControllerParams(
                **{k: v[k] for k in _PARAM_FIELDS if k != "constrained"},
                constrained=bool(v["constrained"]),
            )
        return self._cp

    def _compute(self) -> core.ControlOutput:
        v = self._val
        key = (v["y"], v["y_dot"], v["y_ref"], v["y_ref_dot"], v["y_ref_ddot"])
        if key != self._key:
            self._out = core.control(self._params(), *key)
            self._key = key
        return self._out

    def _initialize(self):
        self._params()
        self._above = False

    def _step(self, t, h):
        out = self._compute()
        if h > out.h_stable:
            if not getattr(self, "_above", False):
                self._above = True
                self._warning(
                    f"communication step {h!r} s exceeds h_stable = {out.h_stable!r} s: the "
                    "zero-order-hold loop is unstable at this state (DESIGN 5); reduce the step"
                )
        else:
            self._above = False

    def _output(self, name):
        return self._compute()[_OUT_INDEX[name]]

    def _extra_state(self):
        return {"above": getattr(self, "_above", False)}

    def _restore(self, extra):
        self._above = bool(extra.get("above", False))
