"""Error-controlled variable communication steps with rollback (docs/design.md,
section "Co-simulation algorithms").

Two algorithms share this frame: "adaptive" (explicit zero-order-hold coupling)
and "implicit" (the held feedthrough outputs iterated to their end-of-step
values, so that a stiff loop stays stable at steps far above ``h_stable``).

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
from ..engine.plan import Plan, Port, Signal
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
        return _error_norm(big, states, rtol, atol)


def _error_norm(ref: list[float], states: list[Signal], rtol: float,
                atol: float) -> float:
    """max |a - b| / (atol + rtol max(|a|, |b|)) over the coupled states (inf for NaN)."""
    err = 0.0
    for a, (buf, i) in zip(ref, states):
        b = buf[i]
        d = abs(a - b) / (atol + rtol * max(abs(a), abs(b)))
        if not d <= err:  # also catches NaN
            err = d if math.isfinite(d) else math.inf
    return err


def _partition(plan: Plan) -> tuple[list[Port], list[Port]]:
    """(loop, sources) in Gauss-Seidel order: the ports the coupling unknowns reach
    through the connections (they are re-stepped in every iteration), and the rest
    (stepped once per trial step)."""
    links = {id(buf) for buf, _ in plan.feedthrough}
    start = {p.name for p in plan.ports if id(p.out_buf) in links}
    sources_of = {p.name: {q.name for q in plan.ports
                           if any(src is q.out_buf for _, src, _ in p.links)}
                  for p in plan.ports}
    reached: set[str] = set()
    frontier = {n for n, srcs in sources_of.items() if srcs & start}
    while frontier:
        reached |= frontier
        frontier = {n for n, srcs in sources_of.items() if srcs & reached} - reached
    loop = [p for p in plan.order if p.name in reached | start]
    return loop, [p for p in plan.order if p.name not in reached | start]


class ImplicitStep(AdaptiveStep):
    """The "implicit" algorithm: the feedthrough outputs held over a step (the
    controller's v) are solved for their end-of-step values, u = G(u), by a secant
    iteration per coupling variable with rollback (G: restore the instances the
    unknowns reach, hold u, one Gauss-Seidel step of them, read the feedthrough
    outputs again). This is a backward-Euler coupling: stable for steps far beyond
    ``h_stable``. Instances the unknowns do not reach (the trajectory, the
    disturbance) are stepped once per trial step, before the others.

    Error estimate (embedded, no step doubling): the first evaluation G(u0), with
    u0 the outputs at the step start, is the explicit Gauss-Seidel step. Forward
    and backward zero-order holds err by about the same amount in opposite
    directions, so their difference is a (conservative) estimate of the coupling
    error of the step.

    The iteration starts from the explicit point with the secant slope of the
    previous step (so that its first correction is a Newton step already), and
    ends (``_converged``) when the residual is below ``RTOL`` (1 + |u|) (for the
    controller's voltage, 1e-6 V per volt), or as soon as what is left of it would
    move the coupled states by at most ``KAPPA`` of the tolerance: beyond that,
    iterating changes the states by less than the step control ignores.
    """

    implicit = True
    #: Secant iterations per step, and the relative residual that ends them.
    MAX_ITER, RTOL = 12, 1e-6
    #: What the iteration may leave of the coupled states, in the error norm (the step
    #: control accepts up to 1): a tenth of the tolerance.
    KAPPA = 0.1

    def __call__(self, plan: Plan, rec: Recorder,
                 progress: Callable[[int], None] | None) -> int:
        self.links = plan.feedthrough
        self.loop, self.sources = _partition(plan)
        self.slopes: list[float | None] = [None] * len(self.links)
        self._states = plan.state_outputs
        self._tol = (plan.experiment.tolerance, plan.experiment.abs_tolerance)
        #: (unknowns, residual, coupled states) of each evaluation of this trial
        self._history: list[tuple[list[float], list[float], list[float]]] = []
        return super().__call__(plan, rec, progress)

    def _trial(self, states: list[Signal], saved: States, t: float, h: float,
               rtol: float, atol: float) -> float:
        self._begin(t, h)
        self._history = []
        if not self.links:
            self._step(self.order, t, h)
            return 0.0
        self._step(self.sources, t, h)
        u0 = self._predict([buf[i] for buf, i in self.links], t, h)
        r0 = self._residual(saved, u0, t, h, False)
        explicit = [buf[i] for buf, i in states]
        if self._converged(r0, u0):
            return 0.0
        u1 = [a - q / m if m else a + 1e-6 * (1.0 + abs(a))
              for a, q, m in zip(u0, r0, self._initial_slopes(h))]
        u1, r1 = self._damped(saved, u0, u1, t, h)
        for _ in range(self.MAX_ITER):
            if self._converged(r1, u1):
                return _error_norm(explicit, states, rtol, atol)
            self.slopes = [(q1 - q0) / (a1 - a0) if a1 != a0 and q1 != q0 else 1.0
                           for a0, a1, q0, q1 in zip(u0, u1, r0, r1)]
            u2 = [a - q / m for a, q, m in zip(u1, r1, self.slopes)]
            u0, r0 = u1, r1
            u1, r1 = self._damped(saved, u0, u2, t, h)
        raise FMUCallError(_not_converged(self.order[-1].name, t, r1))

    def _begin(self, t: float, h: float) -> None:
        """Before a trial step from t (hook of the second-order coupling)."""

    def _step(self, ports: list[Port], t: float, h: float) -> None:
        """One Gauss-Seidel step of ``ports`` that may be rolled back."""
        gauss_seidel_step(ports, t, h, True)

    def _predict(self, u: list[float], t: float, h: float) -> list[float]:
        """The first guess of the unknowns from their values at t: held."""
        return u

    def _initial_slopes(self, h: float) -> list[float | None]:
        """The residual slopes to start a step of h with: the last secant slopes."""
        return self.slopes

    def _converged(self, r: list[float], u: list[float]) -> bool:
        """The residual is below ``RTOL`` (1 + |u|), or what is left of the iteration
        moves the coupled states by at most ``KAPPA`` in the error norm. From the last
        two evaluations (u0, x0), (u1, x1): the states move by about
        |x1 - x0| |du / (u1 - u0)| for a change du of the unknowns, and what the secant
        would still change, r1 over the residual's slope (>= 1 in the loop here), is at
        most |r1|: the test is |x1 - x0| max |r1 / (u1 - u0)| <= KAPPA."""
        if all(abs(q) <= self.RTOL * (1.0 + abs(a)) for q, a in zip(r, u)):
            return True
        if len(self._history) < 2:
            return False
        (u0, r0, x0), (u1, r1, x1) = self._history[-2], self._history[-1]
        left = 0.0
        for a0, a1, q1 in zip(u0, u1, r1):
            if a0 == a1:
                return False
            left = max(left, abs(q1 / (a1 - a0)))
        moved = _error_norm(x0, [(x1, k) for k in range(len(x1))], *self._tol)
        if moved * left > self.KAPPA:
            return False
        # keep the secant slopes current for the next step (the loop would have)
        self.slopes = [(q1 - q0) / (a1 - a0) if a1 != a0 and q1 != q0 else 1.0
                       for a0, a1, q0, q1 in zip(u0, u1, r0, r1)]
        return True

    def _residual(self, saved: States, u: list[float], t: float, h: float,
                  rewind: bool) -> list[float]:
        """u - G(u): hold u over the step of the loop instances, read the unknowns."""
        if rewind:  # the step below reads its inputs from the buffers: no read needed
            restore(self.loop, saved, t, read=False)
        for (buf, i), val in zip(self.links, u):
            buf[i] = val
        self._step(self.loop, t, h)
        self.iterations += 1
        r = [a - buf[i] for a, (buf, i) in zip(u, self.links)]
        self._history.append((u, r, [buf[i] for buf, i in self._states]))
        return r

    def _damped(self, saved: States, u_prev: list[float], u_new: list[float],
                t: float, h: float) -> tuple[list[float], list[float]]:
        """Evaluate at u_new; on a discarded step (a bound left) halve the update."""
        for _ in range(6):
            try:
                return u_new, self._residual(saved, u_new, t, h, True)
            except FMUCallError as exc:
                if exc.error.status != "discard":
                    raise
                u_new = [0.5 * (a + b) for a, b in zip(u_prev, u_new)]
        return u_new, self._residual(saved, u_new, t, h, True)


def _not_converged(instance: str, t: float, r: list[float]) -> RunFailure:
    return RunFailure(instance, "implicit coupling", t, "discard",
                    f"the secant iteration did not converge (residual {max(map(abs, r)):.3g})")


__all__ = ["AdaptiveStep", "ImplicitStep"]
