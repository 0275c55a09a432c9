"""The implicit couplings, "implicit" and "implicit2" (docs/design.md, section
"Co-simulation algorithms"), on the frame of adaptive.py.

``ImplicitStep`` ("implicit") holds the coupling unknowns (the controller's v) at
their end-of-step value over a step: a backward zero-order hold, first order, so that
a stiff loop stays stable at steps far above ``h_stable``. ``TrapezoidalStep``
("implicit2"): an FMU that declares canInterpolateInputs and integrates its inputs over a step (its
connected outputs depend on no input: the plant) sees each connected input vary
linearly from its value at t to its value at t + h (fmi2SetRealInputDerivatives,
order 1: the trapezoidal coupling). The unknowns are still the end-of-step values
u, solved by the same secant iteration with rollback; the slope over the step is
(u - u(t)) / h. The trajectory and the disturbance, stepped first, give their end
values directly, so F_ext is interpolated too.

Error estimate (embedded): the first evaluation is the explicit predictor
u(t) + h u'(t), with u'(t) from fmi2GetRealOutputDerivatives of the unknown's FMU
(maxOutputDerivativeOrder >= 1; the controller's rate, after its inputs' rates
from the FMUs that provide them were passed on with fmi2SetRealInputDerivatives).
Both the linear extrapolation and the chord err by O(h^2) in u, by opposite signs:
with u = u0 + u' s + u'' s^2/2 over a step, the predictor errs by -u'' s^2/2 and the
chord by u'' s (h - s)/2, which over a short step move y_dot by -c u'' h^3/6 and
+c u'' h^3/12 and y by -c u'' h^4/24 and +c u'' h^4/24 (c: the plant's gain from v
to acceleration). The chord's own error is a third (y_dot) to a half (y) of the
difference of the coupled states between the predictor and the converged step; half
that difference (``ESTIMATE_FRACTION``) is the O(h^3) estimate of the local coupling
error, and the step size follows err^(-1/3).

Hold or ramp, per step: the chord is stable at any step but not L-stable. Where the
stiff loop near the bound relaxes within a step (a start transient, a push), the
linear predictor overshoots and the estimate shrinks the steps to the relaxation
time, while the backward hold damps the relaxation. From each step both estimates
follow (``_hold_next``), and the next step takes the coupling with the longer
predicted step: the ramp unless the hold's is twice as long (``HOLD_PREFERENCE``).
A held step is the step of "implicit": held unknowns, held predictor, the whole
difference as a first-order estimate, err^(-1/2).

Per connection, from the modelDescription: an unknown that reaches an FMU that
cannot interpolate is held there (backward hold) and predicted held (the forward
hold), and an unknown whose FMU provides no output derivative is predicted held;
either makes the estimate first order, and then the step control, the estimate and
the end of the iteration are those of "implicit" (with no interpolated input at all,
the run is the "implicit" run).
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

from ..engine.coupling import States, gauss_seidel_step, ramp_step, restore
from ..engine.plan import Plan, Port, Signal
from ..engine.recorder import Recorder
from ..errors import FMUCallError, RunFailure
from .adaptive import GROW, SAFETY, AdaptiveStep, error_norm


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
                return error_norm(explicit, states, rtol, atol)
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
        moved = error_norm(x0, [(x1, k) for k in range(len(x1))], *self._tol)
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


class _Rates:
    """fmi2GetRealOutputDerivatives (order 1) of some outputs of one port."""

    def __init__(self, port: Port, positions: list[int]) -> None:
        n = len(positions)
        self.port = port
        self.n = n
        self.vr = (ctypes.c_uint * n)(*(port.out_vr[i] for i in positions))
        self.orders = (ctypes.c_int * n)(*[1] * n)
        self.values = (ctypes.c_double * n)()

    def read(self, t: float) -> Any:
        instance = self.port.instance
        if (status := instance.get_output_derivatives(self.vr, self.n, self.orders,
                                                   self.values)) > 1:
            instance.raise_on_error("fmi2GetRealOutputDerivatives", status, t)
        return self.values


class _Feed:
    """The rates of some connected inputs of a port, from their sources' output
    derivatives (fmi2GetRealOutputDerivatives -> fmi2SetRealInputDerivatives)."""

    def __init__(self, port: Port, sources: list[tuple[_Rates, int]],
                 inputs: list[int]) -> None:
        n = len(inputs)
        self.port = port
        self.sources = sources  # (rates of a source port, position there), per input
        self.n = n
        self.vr = (ctypes.c_uint * n)(*(port.in_vr[j] for j in inputs))
        self.orders = (ctypes.c_int * n)(*[1] * n)
        self.values = (ctypes.c_double * n)()

    def pass_on(self, t: float) -> None:
        read: dict[int, Any] = {}
        for k, (rates, i) in enumerate(self.sources):
            vals = read.get(id(rates))
            if vals is None:
                vals = read[id(rates)] = rates.read(t)
            self.values[k] = vals[i]
        instance = self.port.instance
        if (status := instance.set_input_derivatives(self.vr, self.n, self.orders,
                                                  self.values)) > 1:
            instance.raise_on_error("fmi2SetRealInputDerivatives", status, t)


class TrapezoidalStep(ImplicitStep):
    """The "implicit2" algorithm: ``ImplicitStep`` with the unknowns interpolated
    linearly over the step where the FMUs allow (module docstring)."""

    #: The chord's own error as a fraction of its difference to the predictor's (module
    #: docstring): 1/3 in y_dot and 1/2 in y over a short step; the larger is taken.
    ESTIMATE_FRACTION = 0.5
    #: How much longer the hold's predicted step must be than the ramp's for the next
    #: step to hold (``_hold_next``).
    HOLD_PREFERENCE = 2.0

    def __call__(self, plan: Plan, rec: Recorder,
                 progress: Callable[[int], None] | None) -> int:
        owners = {id(p.out_buf): p for p in plan.ports}
        unknown = {(id(buf), i) for buf, i in plan.feedthrough}
        feed_owners = {id(buf) for buf, _ in plan.feedthrough}
        #: ports whose inputs are interpolated: they integrate them (no feedthrough output
        #: is connected) and can interpolate
        self.ramped = [p for p in plan.ports if p.links and p.set_rates is not None
                       and id(p.out_buf) not in feed_owners]
        ramped = {p.name for p in self.ramped}
        held = [p for p in plan.ports for _, src, i in p.links
                if (id(src), i) in unknown and p.name not in ramped]
        # the unknowns' rates at t, by the chain rule through their FMUs' inputs
        rate_of: dict[str, _Rates] = {}
        self.unknown_rates: list[tuple[_Rates, int] | None] = []
        self.feeds: list[_Feed] = []
        for buf, i in plan.feedthrough:
            port = owners[id(buf)]
            dests = [p.name for p in plan.ports for _, src, k in p.links
                     if src is buf and k == i]
            if not port.instance.max_output_order or not set(dests) <= ramped:
                self.unknown_rates.append(None)  # predicted held: a first-order estimate
                continue
            if port.name not in rate_of:
                outs = sorted({k for b, k in plan.feedthrough if b is buf})
                rate_of[port.name] = _Rates(port, outs)
                feed = self._feed(port, owners)
                if feed is not None:
                    self.feeds.append(feed)
            rates = rate_of[port.name]
            self.unknown_rates.append((rates, list(rates.vr).index(port.out_vr[i])))
        self.coupling_order = 2 if not held and None not in self.unknown_rates else 1
        #: the first-order estimate as "implicit" takes it (whole, residual test only)
        self.fraction = self.ESTIMATE_FRACTION if self.coupling_order == 2 else 1.0
        self._rates_t: float | None = None
        #: the coupling of the step being tried (True: the backward hold of "implicit")
        #: and of the last trial (whose estimate the step factor is for)
        self._hold = self._held_now = False
        self.held_trials = 0
        #: the unknowns at t, where the predictor starts
        self._begin_u: list[float] | None = None
        self._slopes_h: float | None = None
        self._rates: list[float | None] = []
        #: per ramped port, per link: the index of the unknown it carries (None: a source's)
        position = {(id(buf), i): k for k, (buf, i) in enumerate(plan.feedthrough)}
        self._unknown_at = {p.name: [position.get((id(src), i)) for _, src, i in p.links]
                            for p in self.ramped}
        #: the unknowns' values the last accepted step ended with (where the ramps start)
        self._start_u: list[float] | None = None
        self._trial_t: float | None = None
        try:
            return super().__call__(plan, rec, progress)
        finally:
            self.stats["coupling_order"] = self.coupling_order
            if self.coupling_order == 2:
                self.stats["held_trials"] = self.held_trials

    @staticmethod
    def _feed(port: Port, owners: dict[int, Port]) -> _Feed | None:
        """The rates of ``port``'s inputs that its sources provide (None: none, or the
        port cannot interpolate)."""
        if port.set_rates is None:
            return None
        per_source: dict[str, tuple[Port, list[int], list[int]]] = {}
        for j, src, i in port.links:
            s = owners[id(src)]
            if s.instance.max_output_order:
                entry = per_source.setdefault(s.name, (s, [], []))
                entry[1].append(j)
                entry[2].append(i)
        if not per_source:
            return None
        sources: list[tuple[_Rates, int]] = []
        inputs: list[int] = []
        for s, js, outs in per_source.values():
            positions = sorted(set(outs))
            rates = _Rates(s, positions)
            for j, i in zip(js, outs):
                sources.append((rates, positions.index(i)))
                inputs.append(j)
        return _Feed(port, sources, inputs)

    def _begin(self, t: float, h: float) -> None:
        """The interpolated inputs' values at t (before any port steps: a source's output
        at t; an unknown's end value in the last accepted step), and the unknowns' rates
        at t (once per t: a retried step starts from the same state). The plant's inputs
        stay continuous: a step's ramp starts from the end value u1 the last accepted
        step converged to, what the plant saw, not from the controller's G(u1) = u1 - r1
        (a jump the stiff loop near the bound is sensitive to)."""
        if t != self._trial_t and self._history:  # the last trial was accepted
            self._start_u = self._history[-1][0]
        self._trial_t = t
        start_u = self._start_u
        self.starts = {p.name: [src[i] if k is None or start_u is None else start_u[k]
                                for (_, src, i), k in zip(p.links, self._unknown_at[p.name])]
                       for p in self.ramped}
        self._history = []
        self._begin_u = None
        if self._rates_t != t:
            # the interpolated inputs at their values at t first (the rates read below
            # depend on them: the plant's acceleration)
            for p in self.ramped:
                buf = p.in_buf
                for (j, _, _), a in zip(p.links, self.starts[p.name]):
                    buf[j] = a
                if (status := p.set_inputs()) > 1:
                    p.instance.raise_on_error("fmi2SetReal", status, t)
            for feed in self.feeds:
                feed.pass_on(t)
            read: dict[int, Any] = {}
            out: list[float | None] = []
            for entry in self.unknown_rates:
                if entry is None:
                    out.append(None)
                    continue
                rates, k = entry
                vals = read.get(id(rates))
                if vals is None:
                    vals = read[id(rates)] = rates.read(t)
                out.append(vals[k])
            self._rates, self._rates_t = out, t

    def _trial(self, states: list[Signal], saved: States, t: float, h: float,
               rtol: float, atol: float) -> float:
        raw = super()._trial(states, saved, t, h, rtol, atol)
        if self.coupling_order == 1:
            return raw
        self._held_now = self._hold
        self.held_trials += self._hold
        self._hold = self._hold_next(raw, h)
        return raw if self._held_now else self.fraction * raw

    def _hold_next(self, raw: float, h: float) -> bool:
        """Whether the next step holds (True) or ramps: the one this step predicts the
        longer step for, the ramp unless the hold's is ``HOLD_PREFERENCE`` times longer.

        The coupled states' difference to the predictor's (``raw``, in the error norm)
        scales with the predictor's distance to the converged end values u*: d_lin for
        the linear predictor u(t) + h u'(t) of the ramp, d_hold for the held u(t); a held
        value moves the states about twice as much as the same change of a ramp's end
        value (the mean of s/h over the step). So from one step both estimates follow:
        ramp ``ESTIMATE_FRACTION`` raw (d_lin / d_hold, held), O(h^3), factor err^(-1/3);
        hold 2 raw d_hold / d_lin (ramped), O(h^2), factor err^(-1/2). On a smooth stretch
        the ramp's is far smaller; where the stiff loop relaxes within the step, the
        linear predictor overshoots (h |u'| far above |u* - u(t)|) and the backward hold,
        which damps the relaxation, takes the longer steps."""
        end = self._history[-1][0] if self._history else None
        if end is None or self._begin_u is None or not raw > 0.0:
            return self._hold
        d_lin = d_hold = 0.0
        for a, b, rate in zip(self._begin_u, end, self._rates):
            if rate is not None:
                d_lin = max(d_lin, abs(a + h * rate - b))
                d_hold = max(d_hold, abs(a - b))
        if not (d_lin > 0.0 and d_hold > 0.0):
            return self._hold
        if self._hold:
            err_hold, err_ramp = raw, self.fraction * raw * d_lin / (2.0 * d_hold)
        else:
            err_hold, err_ramp = 2.0 * raw * d_hold / d_lin, self.fraction * raw
        f_hold = min(GROW, SAFETY / math.sqrt(err_hold))
        f_ramp = min(GROW, SAFETY / err_ramp ** (1.0 / 3.0))
        return f_hold > self.HOLD_PREFERENCE * f_ramp

    def _factor(self, err: float) -> float:
        """The step factor for the last trial's estimate: err^(-1/2) after a held step
        (first order), err^(-1/3) after a ramped one."""
        if self.coupling_order == 1:
            return super()._factor(err)
        return SAFETY / (math.sqrt(err) if self._held_now else err ** (1.0 / 3.0))

    def _initial_slopes(self, h: float) -> list[float | None]:
        """The last secant slopes of r(u) = u - G(u), rescaled to a step of h: G's
        dependence on the end value grows about linearly with h over short steps."""
        prev = self._slopes_h
        if prev is not None and h != prev and self.coupling_order == 2:
            k = h / prev
            self.slopes = [m if m is None else 1.0 - (1.0 - m) * k for m in self.slopes]
        self._slopes_h = h
        return self.slopes

    def _step(self, ports: list[Port], t: float, h: float) -> None:
        if self._hold:
            gauss_seidel_step(ports, t, h, True)
        else:
            ramp_step(ports, t, h, self.starts, True)

    def _predict(self, u: list[float], t: float, h: float) -> list[float]:
        """The explicit predictor u(t) + h u'(t) (held where the rate is unknown, or
        the whole step is held)."""
        self._begin_u = list(u)
        if self._hold:
            return u
        return [a if d is None else a + h * d for a, d in zip(u, self._rates)]


__all__ = ["TrapezoidalStep"]
