"""Disturbance: the external force F_ext(t) on the carriage, a train of pulses.

    F_ext(t) = sum_i a_i p((t - t_i) / width),  0 <= t - t_i < width
    p(s) = 1 (shape 0, rectangular) or (1 - cos(2 pi s))/2 (shape 1, raised cosine)
    a_i = amplitude, or (-1)^i amplitude if ``alternate``

The paper pushes the carriage at 7, 9, 11 (and 13) s (Sec. V-B) without giving
shape, width or size; all are parameters here. The output is the force at the
FMU's current time.
"""

from __future__ import annotations

from ..core import PulseTrain
from .var import BOOLEAN, INTEGER, OUTPUT, PARAMETER, REAL, STRING, Var

MODEL_NAME = "Disturbance"
DESCRIPTION = "External disturbance force on the PMLM carriage: a train of force pulses."
#: (start, stop, step) in s.
DEFAULT_EXPERIMENT = (0.0, 20.0, 1e-3)

_D = PulseTrain()

VARIABLES: tuple[Var, ...] = (
    Var("F_ext", REAL, OUTPUT, None, "N", "Disturbance force at the current time, +y positive"),
    Var("start_times", STRING, PARAMETER, ",".join(f"{t:g}" for t in _D.start_times), None,
        "Pulse start times in s, separated by commas or spaces"),
    Var("width", REAL, PARAMETER, _D.width, "s", "Duration of each pulse (> 0)", min=0.0),
    Var("amplitude", REAL, PARAMETER, _D.amplitude, "N", "Peak force of each pulse"),
    Var("alternate", BOOLEAN, PARAMETER, _D.alternate, None,
        "Flip the sign of every second pulse"),
    Var("shape", INTEGER, PARAMETER, _D.shape, None, "0 rectangular, 1 raised cosine",
        min=0, max=1,
        enumeration=("PulseShape", (
            ("rectangular", "p(s) = 1"),
            ("raised_cosine", "p(s) = (1 - cos(2 pi s))/2")))),
)
