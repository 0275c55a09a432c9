"""Trajectory: the reference y_ref(t) with its derivatives (Sec. V, eq (44)-(45)).

    step (kind 0, "step"):         y_ref = offset + amplitude for t >= t0          eq (44)
    sine (kind 1, "sine"):         y_ref = offset + amplitude sin(omega (t - t0))  eq (45)
    smooth step (kind 2, "smooth_step"): offset + amplitude (10 s^3 - 15 s^4 + 6 s^5),
                          s = (t - t0)/rise_time in [0, 1] (C2)

``kind`` is an FMI Enumeration (TrajectoryKind) with these items; the FMU reads and
writes it as an Integer, so 0, 1, 2 still work.

Before t0 the reference is ``offset``. Outputs are the reference at the FMU's
current time (the start time after initialisation, then each communication point).
"""

from __future__ import annotations

from ..core import Trajectory
from .var import INTEGER, OUTPUT, PARAMETER, REAL, Var

MODEL_NAME = "Trajectory"
DESCRIPTION = "Reference trajectory (step, sine or C2 smooth step) for the PMLM controller."
#: (start, stop, step) in s.
DEFAULT_EXPERIMENT = (0.0, 10.0, 1e-3)

_R = Trajectory()

VARIABLES: tuple[Var, ...] = (
    Var("y_ref", REAL, OUTPUT, None, "m", "Reference position at the current time"),
    Var("y_ref_dot", REAL, OUTPUT, None, "m/s", "Reference velocity at the current time"),
    Var("y_ref_ddot", REAL, OUTPUT, None, "m/s2", "Reference acceleration at the current time"),
    Var("kind", INTEGER, PARAMETER, int(_R.kind), None,
        "0 step, 1 sine, 2 smooth (quintic, C2) step", min=0, max=2,
        enumeration=("TrajectoryKind", (
            ("step", "offset + amplitude from t0 on, eq (44)"),
            ("sine", "offset + amplitude sin(omega (t - t0)), eq (45)"),
            ("smooth_step", "quintic (C2) step over rise_time")))),
    Var("amplitude", REAL, PARAMETER, _R.amplitude, "m", "Step height or sine amplitude"),
    Var("omega", REAL, PARAMETER, _R.omega, "rad/s", "Angular frequency of the sine"),
    Var("offset", REAL, PARAMETER, _R.offset, "m", "Value before t0 (and sine centre)"),
    Var("t0", REAL, PARAMETER, _R.t0, "s", "Start time of the step / sine"),
    Var("rise_time", REAL, PARAMETER, _R.rise_time, "s", "Rise time of the smooth step",
        min=0.0),
)
