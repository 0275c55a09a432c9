"""External disturbance force F_ext(t): the pulse train of the paper's experiments.

The paper pushes the carriage by hand at 7, 9, 11 (and 13) s (Sec. V-B) and
gives neither shape, width nor size; these are parameters here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError

RECTANGULAR = 0
RAISED_COSINE = 1


def parse_times(text: str) -> tuple[float, ...]:
    """Parse pulse start times from a string such as "7, 9, 11, 13" (s)."""
    parts = [p for p in text.replace(",", " ").split() if p]
    try:
        times = tuple(float(p) for p in parts)
    except ValueError:
        raise ParameterError("start_times", text, "numbers separated by commas or spaces") from None
    if any(not math.isfinite(t) for t in times):
        raise ParameterError("start_times", text, "finite numbers")
    return tuple(sorted(times))


@dataclass(frozen=True)
class PulseTrain:
    """Force pulses of ``width`` s and peak ``amplitude`` N starting at ``start_times``.

    ``alternate`` flips the sign of every second pulse. ``shape`` is 0 for a
    rectangular pulse, 1 for a raised cosine (C1, peak at mid-width). Defaults: the
    paper's push times, and no force (amplitude 0).
    """

    start_times: tuple[float, ...] = (7.0, 9.0, 11.0, 13.0)
    width: float = 0.2
    amplitude: float = 0.0
    alternate: bool = False
    shape: int = RAISED_COSINE

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width) and self.width > 0.0):
            raise ParameterError("width", self.width, "a finite value > 0")
        if not math.isfinite(self.amplitude):
            raise ParameterError("amplitude", self.amplitude, "a finite number")
        if self.shape not in (RECTANGULAR, RAISED_COSINE):
            raise ParameterError("shape", self.shape, "0 (rectangular) or 1 (raised cosine)")
        if any(not math.isfinite(t) for t in self.start_times):
            raise ParameterError("start_times", self.start_times, "finite numbers")
        object.__setattr__(self, "start_times", tuple(sorted(self.start_times)))

    def force(self, t: float) -> float:
        """F_ext(t) in N (positive along +y)."""
        total = 0.0
        for i, t_s in enumerate(self.start_times):
            tau = t - t_s
            if 0.0 <= tau < self.width:
                a = -self.amplitude if (self.alternate and i % 2) else self.amplitude
                if self.shape == RAISED_COSINE:
                    a *= 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / self.width))
                total += a
        return total

    def breakpoints(self) -> tuple[float, ...]:
        """Pulse start and end times (for ODE solvers)."""
        return tuple(sorted({t for s in self.start_times for t in (s, s + self.width)}))
