"""The fixed-step sampled-data loop: controller held over each step (zero-order hold).

This is what a fixed-step Gauss-Seidel co-simulation of the four FMUs computes
(the controller reads y(t_k), its v_k and the disturbance's F_ext(t_k) are held
while the plant takes its step over [t_k, t_k + h] as the plant FMU takes it,
``core.plant_step``), written once on the core functions: the stability study
bisects over the step with it (``run_sampled``) and the cross-check export replays
the container FMU's coupling with it (``verification.crosscheck.coupling_error``).
It stops at the first error (a bound crossing, a non-positive mass, a non-finite
value) and says where.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from ..core import RODAS3, ControlOutput, PlantState, PMLMError, control, plant_step
from ..interfaces.plant import H_INT_DEFAULT, TOLERANCE_DEFAULT
from .monolithic import ClosedLoop


@dataclass(frozen=True)
class PlantNumerics:
    """How the plant integrates inside a step: the PMLMPlant parameters of the same
    names, with the FMU's defaults (RODAS3, h_int = 1 ms, tolerance 1e-8)."""

    integrator: int = RODAS3  #: core.RODAS3 (1) or core.RK4 (0)
    h_int: float = H_INT_DEFAULT  #: largest sub-step (s)
    tolerance: float = TOLERANCE_DEFAULT  #: RODAS3's relative tolerance


class LoopError(PMLMError):
    """The zero-order-hold loop cannot go on at time ``t``; ``reason`` says why."""

    def __init__(self, t: float, reason: str) -> None:
        self.t = t
        self.reason = reason
        super().__init__(f"at t = {t!r} s: {reason}")


def zoh_loop(
    loop: ClosedLoop, h: float, n: int, t_start: float = 0.0,
    plant: PlantNumerics = PlantNumerics(),
) -> Iterator[tuple[PlantState, ControlOutput]]:
    """Yield the plant's state and the controller's output at t_k = t_start + k h, k = 0..n.

    Between two samples the plant advances by ``core.plant_step`` with v_k and
    F_ext(t_k) held and the numerics ``plant`` (the RODAS3 first sub-step carried
    from step to step, as in the FMU). Raises LoopError (with the time) at the
    first core error or non-finite state.
    """
    p, cp, traj, dist = loop.plant, loop.controller, loop.trajectory, loop.disturbance
    s = PlantState(t_start, loop.y0, loop.y_dot0)
    h_next = None
    t = t_start
    try:
        for k in range(n + 1):
            t = t_start + k * h
            s = PlantState(t, s.y, s.y_dot)
            u = control(cp, s.y, s.y_dot, *traj.evaluate(t))
            yield s, u
            if k == n:
                return
            s, h_next = plant_step(p, s, u.v, dist.force(t), h, plant.h_int,
                                   plant.integrator, plant.tolerance, h_next)
            if not (math.isfinite(s.y) and math.isfinite(s.y_dot)):
                raise LoopError(t, f"the state is not finite (y = {s.y!r} m)")
    except LoopError:
        raise
    except PMLMError as exc:
        raise LoopError(t, str(exc)) from exc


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
    loop: ClosedLoop, t_stop: float, h: float, t_start: float = 0.0,
    plant: PlantNumerics = PlantNumerics(), v_limit: float = 1e12,
) -> SampledRun:
    """Run the ZOH loop with communication step ``h`` until ``t_stop`` or the first error.

    A run also counts as diverged when |v| exceeds ``v_limit`` (the loop has blown up).
    """
    n = int(round((t_stop - t_start) / h))
    y_peak = abs(loop.y0)
    v_peak = 0.0
    h_min = math.inf
    maxe = 0.0
    try:
        for s, u in zoh_loop(loop, h, n, t_start, plant):
            y_peak = max(y_peak, abs(s.y))
            if not abs(u.v) < v_limit:
                return SampledRun(False, s.t, y_peak, abs(u.v), h_min, maxe,
                                  f"|v| = {u.v:.3g} V")
            v_peak = max(v_peak, abs(u.v))
            h_min = min(h_min, u.h_stable)
            maxe = max(maxe, abs(u.e))
    except LoopError as exc:
        return SampledRun(False, exc.t, y_peak, v_peak, h_min, maxe, exc.reason)
    return SampledRun(True, t_start + n * h, y_peak, v_peak, h_min, maxe)
