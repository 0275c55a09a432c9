"""Error-controlled variable communication steps with rollback (docs/design.md,
section "Co-simulation algorithms").

The "adaptive" algorithm (explicit zero-order-hold coupling); the frame the implicit
ones of implicit.py build on.

Each macro step of length h is taken twice from the same saved FMU states
(fmi2GetFMUstate): once as one Gauss-Seidel step of h, once as two steps of
h/2. The difference of the coupled state outputs (outputs that depend on no
input, such as the plant's y and y_dot) estimates the zero-order-hold coupling
error; the two-half-step result is kept when the error is within tolerance,
otherwise every FMU is rolled back (fmi2SetFMUstate) and the step retried
shorter. A doStep that returns fmi2Discard (a trial step that left the bounds,
say) is also a rejection, as long as the step can still shrink. The next step
is also bounded by every ``h_stable`` output (the controller's own stability
limit) and lands on the output grid, where the recorder samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from ..engine.coupling import States, free, gauss_seidel_step, read_all, restore, save
from ..engine.interrupt import REQUESTED, stop_here
from ..engine.plan import Plan, Signal
from ..engine.recorder import Recorder
from ..errors import FMUCallError, RunFailure

#: Step growth and shrink limits, and the safety factor on the error-based step.
GROW, SHRINK, SAFETY = 2.0, 0.2, 0.9
#: Fraction of the smallest ``h_stable`` output a step may take.
STABLE_FRACTION = 0.8


class AdaptiveStep:
    """The "adaptive" algorithm; after a run, ``stats`` holds accepted/rejected counts."""

    #: True for the implicit coupling (ImplicitStep).
    implicit = False
    #: Order of the local error estimate in h minus 1: the step size follows
    #: err^(-1/(order + 1)) (1: the zero-order-hold couplings, local error O(h^2)).
    coupling_order = 1

    def __init__(self) -> None:
        self.steps = 0
        self.extremes = (math.inf, -math.inf)
        self.stats: dict[str, Any] = {}
        self.iterations = 0

    def __call__(self, plan: Plan, rec: Recorder,
                 progress: Callable[[int], None] | None) -> int:
        self.order = plan.order
        ex = plan.experiment
        states = plan.state_outputs
        stable = plan.h_stable
        rtol, atol = ex.tolerance, ex.abs_tolerance
        interval = plan.grid.interval
        t, t_stop = ex.start, ex.stop
        n_out = plan.grid.points
        k_out = 1
        h = min(ex.step, ex.max_step)
        accepted = rejected = discarded = 0
        h_lo, h_hi = math.inf, 0.0
        lo, hi = math.inf, -math.inf
        bbuf, bi = plan.bound if plan.bound else (None, 0)
        tick = max(1, ex.n_steps // 200)
        try:
            while k_out <= n_out:
                if REQUESTED.is_set():
                    raise stop_here(t)
                if accepted + rejected >= ex.max_steps:
                    raise FMUCallError(RunFailure(
                        "master", self.__class__.__name__, t, "error",
                        f"{accepted + rejected} steps (accepted + rejected) before reaching "
                        f"t = {t_stop:g} s, the limit; raise it with --max-steps "
                        "([experiment] max_steps) or loosen the tolerance"))
                t_out = min(t_stop, ex.start + k_out * interval)
                h_cap = ex.max_step
                for buf, i in stable:
                    h_cap = min(h_cap, STABLE_FRACTION * buf[i])
                h = max(ex.min_step, min(h, h_cap))
                last = t + h >= t_out * (1.0 - 1e-12) - 1e-15
                if last:
                    h = t_out - t
                saved = save(self.order, t)
                try:
                    err = self._trial(states, saved, t, h, rtol, atol)
                except FMUCallError as exc:
                    restore(self.order, saved, t)
                    free(self.order, saved)
                    if exc.error.status != "discard" or h <= ex.min_step:
                        raise
                    rejected += 1
                    discarded += 1
                    h = max(ex.min_step, 0.25 * h)
                    continue
                if err > 1.0 and h > ex.min_step:
                    restore(self.order, saved, t)
                    free(self.order, saved)
                    rejected += 1
                    h = max(ex.min_step, h * max(SHRINK, self._factor(err)))
                    continue
                free(self.order, saved)
                accepted += 1
                h_lo, h_hi = min(h_lo, h), max(h_hi, h)
                t = t_out if last else t + h
                if bbuf is not None:
                    lo, hi = min(lo, bbuf[bi]), max(hi, bbuf[bi])
                if last:
                    read_all(plan, t)
                    rec.sample(t)
                    k_out += 1
                h_new = h * min(GROW, self._factor(max(err, 1e-12)))
                h = h_new if not last else max(h, h_new)
                if progress is not None and accepted % tick == 0:
                    progress(int((t - ex.start) / (t_stop - ex.start) * ex.n_steps))
        finally:
            self.steps = accepted
            self.extremes = (lo, hi)
            self.stats = {
                "accepted_steps": accepted, "rejected_steps": rejected,
                "discarded_trials": discarded,
                "smallest_step": h_lo if accepted else None,
                "largest_step": h_hi if accepted else None,
                "tolerance": rtol, "abs_tolerance": atol,
            }
            if self.implicit:
                self.stats["coupling_iterations"] = self.iterations
            if progress is not None:
                progress(ex.n_steps)
        return accepted

    def _factor(self, err: float) -> float:
        """The step-size factor for the error norm ``err`` (before the growth limits)."""
        if self.coupling_order == 1:
            return SAFETY / math.sqrt(err)
        return SAFETY / err ** (1.0 / (self.coupling_order + 1))

    def _trial(self, states: list[Signal], saved: States, t: float, h: float,
               rtol: float, atol: float) -> float:
        """Step h once and h/2 twice from ``saved`` (the state of t, restored if the
        step is rejected: every trial doStep may be rolled back); leaves the h/2 result
        in place and returns the error norm of the coupled states (<= 1 is within
        tolerance)."""
        gauss_seidel_step(self.order, t, h, True)
        big = [buf[i] for buf, i in states]
        restore(self.order, saved, t)
        half = 0.5 * h
        gauss_seidel_step(self.order, t, half, True)
        gauss_seidel_step(self.order, t + half, half, True)
        return error_norm(big, states, rtol, atol)


def error_norm(ref: list[float], states: list[Signal], rtol: float,
                atol: float) -> float:
    """max |a - b| / (atol + rtol max(|a|, |b|)) over the coupled states (inf for NaN)."""
    err = 0.0
    for a, (buf, i) in zip(ref, states):
        b = buf[i]
        d = abs(a - b) / (atol + rtol * max(abs(a), abs(b)))
        if not d <= err:  # also catches NaN
            err = d if math.isfinite(d) else math.inf
    return err
