"""The fixed-step sampled-data loop: controller held over each step (zero-order hold).

This is what a fixed-step Gauss-Seidel co-simulation of the FMUs computes
(controller reads y(t_k), its v_k is held while the plant integrates over
[t_k, t_k + h]), written directly on the core functions so that the stability
study can bisect over the step quickly. It stops at the first error (a bound
crossing, a non-finite value) and says where.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core import PlantState, PMLMError, control, integrate
from .monolithic import ClosedLoop


@dataclass(frozen=True)
class SampledRun:
    """Outcome of one fixed-step run."""

    ok: bool
    t_end: float  #: time reached (the failure time if not ok)
    y_peak: float  #: largest |y| reached
    v_peak: float  #: largest |v| applied
    min_h_stable: float  #: smallest h_stable the controller reported
    maxe: float = math.nan  #: largest |y - y_ref| at the sampling instants (m)
    error: str = ""


def run_sampled(
    loop: ClosedLoop, t_stop: float, h: float, h_int: float = 1e-5, t_start: float = 0.0,
    v_limit: float = 1e12,
) -> SampledRun:
    """Run the ZOH loop with communication step ``h`` until ``t_stop`` or the first error.

    A run also counts as diverged when |v| exceeds ``v_limit`` (the loop has blown up).
    """
    cp, p = loop.controller, loop.plant
    s = PlantState(t_start, loop.y0, loop.y_dot0)
    n = int(round((t_stop - t_start) / h))
    y_peak = abs(s.y)
    v_peak = 0.0
    h_min = math.inf
    maxe = 0.0
    for k in range(n):
        t = t_start + k * h
        try:
            u = control(cp, s.y, s.y_dot, *loop.trajectory.evaluate(t))
            if not abs(u.v) < v_limit:
                return SampledRun(False, t, y_peak, abs(u.v), h_min, maxe, f"|v| = {u.v:.3g} V")
            s = integrate(p, PlantState(t, s.y, s.y_dot), u.v, loop.disturbance.force(t), h, h_int)
        except PMLMError as exc:
            return SampledRun(False, t, y_peak, v_peak, h_min, maxe, str(exc))
        if not (math.isfinite(s.y) and math.isfinite(s.y_dot)):
            return SampledRun(False, t, y_peak, v_peak, h_min, maxe, "non-finite state")
        y_peak = max(y_peak, abs(s.y))
        v_peak = max(v_peak, abs(u.v))
        h_min = min(h_min, u.h_stable)
        maxe = max(maxe, abs(u.e))
    return SampledRun(True, t_start + n * h, y_peak, v_peak, h_min, maxe)
