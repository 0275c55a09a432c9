"""Error-controlled plant integrator: the Rosenbrock method RODAS3 on eq (1)-(6).

The plant ODE y' = yd, yd' = a(t, y, yd; v, F_ext), eq (1)/(6), is stiff only
near rest: the regularised sgn(yd) = tanh(yd/v_eps) of eq (3) is a viscous slope
fs/v_eps there (a ~5.7e4 1/s mode with Table 1 and v_eps = 1e-4 m/s), which caps
the explicit RK4 sub-step of ``plant.integrate`` at ``stable_substep`` (~44 us).
A linearly implicit (Rosenbrock) method with the analytic Jacobian
(``plant.acceleration_partials``) has no such limit: its sub-step is chosen by
an embedded error estimate, so it is limited by accuracy only.

Method: RODAS3 of Sandu et al. (1997), in the transformed form of Hairer &
Wanner (Solving ODEs II, Sec. IV.7): four stages, order 3 with an embedded
order-2 solution, gamma = 1/2. Why this one:

- L-stable and stiffly accurate (the solution is the last stage's argument
  plus a correction, and so is the embedded one): in the stick phase yd
  relaxes within ~20 us to a creep of the order of v_eps after every input
  jump, a singular perturbation that such methods follow with long steps, the
  embedded solution included (its estimate does not blow up on stiff modes);
- three evaluations of the acceleration and one Jacobian per step (stage 2
  reuses stage 1's evaluation), each linear solve a hand-written 2x2;
- ROS2 (order 2) needs far more steps at tight tolerances, and ROS3 (two
  evaluations, not stiffly accurate) under-estimates the velocity error at
  stick-slip transitions.

The non-autonomous part (the mass m(t), Sec. V-A) enters through d a/d t
(the gamma_i h f_t terms). v and F_ext are held over the call (zero-order hold), or
vary linearly in t at given rates (``plant.Ramp``: FMI 2.0 input derivatives of order
1); their rates then enter d a/d t too, and stages 3 and 4 (T = t + h) see the inputs
at t + h, so the method keeps its order on the non-autonomous right-hand side.

One safeguard beyond the error estimate: a step that starts, ends or crosses
within 20 v_eps of yd = 0 is also rejected when the Jacobian changed over it by
gamma h |delta(d a/d yd)| > 0.02. At a breakaway from stick after a large input
jump the friction slope can fall five-fold within one step, and the embedded
estimate then under-read the velocity error by 40-70x (seen); the partials at the
step's end are those of the next step, so the check costs one extra Jacobian
only on the last step of a call, and only near rest.

References: A. Sandu, J. G. Verwer, J. G. Blom, E. J. Spee, G. R. Carmichael,
F. A. Potra, "Benchmarking stiff ODE solvers for atmospheric chemistry
problems II: Rosenbrock solvers", Atmospheric Environment 31(20):3459-3472,
1997 (the RODAS3 coefficients); E. Hairer, G. Wanner, "Solving Ordinary
Differential Equations II", 2nd ed., Springer 1996, Sec. IV.7 (Rosenbrock
methods, transformed variables, step-size control).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .errors import ParameterError, PMLMError
from .params import PlantParams
from .plant import (
    PlantState,
    Ramp,
    acceleration,
    acceleration_partials,
    check_mass,
    integrate,
    ramp,
)

# Default tolerances of ``integrate_adaptive``: over 0.5 s of stick, slip and reversals
# (benchmarks/plant_integrator.py) position errors of 2e-9 m (0.1 ms communication steps)
# and 6e-9 m (1 ms), below those of core.integrate with h_int = 5e-5, velocity errors
# 1e-2..0.5 of RK4's. rtol 1e-6, atol 1e-9, atol_v 1e-6 costs 20 % (0.1 ms) to 2.6x (1 ms)
# fewer evaluations, with position errors up to ~1e-7 m at 1 ms.
#: Default relative tolerance (of y and yd).
RTOL = 1e-8
#: Default absolute tolerance of the position y (m).
ATOL = 1e-10
#: Default absolute tolerance of the velocity yd (m/s).
ATOL_V = 1e-8
#: The plant's integrators, by the value of the PMLMPlant parameter ``integrator``.
RK4, RODAS3 = 0, 1

_SAFETY = 0.9
_FAC_MIN = 0.2
_FAC_MAX = 5.0
_MAX_STEPS = 1_000_000
_KAPPA = 0.02  # bound on gamma h |delta(d a/d yd)| over a step near yd = 0


class IntegrationError(PMLMError):
    """The plant integration cannot proceed: the step size fell below the minimum."""


class StepStats(NamedTuple):
    """Work done by one ``integrate_adaptive`` call.

    ``h_next`` is the suggested first sub-step of the next call (pass it as
    ``h0``); ``f_evals`` counts evaluations of the acceleration, one of them per
    Jacobian (``jac_evals``); ``steps`` are accepted, ``rejected`` rejected sub-steps.
    """

    h_next: float
    steps: int
    rejected: int
    f_evals: int
    jac_evals: int


def _stages(
    p: PlantParams, t: float, y: float, yd: float, v: float, F_ext: float, h: float,
    d: tuple[float, float, float, float],
) -> tuple[float, float, float, float] | None:
    """One RODAS3 step from the partials ``d`` = (a, a_y, a_yd, a_t) at (t, y, yd).

    ``v`` and ``F_ext`` are the inputs at t + h (where stages 3 and 4 evaluate the
    acceleration); ``d`` holds those at t, and in a_t their rates. Returns (y1, yd1,
    err_y, err_yd), or None if the iteration matrix is not invertible for this h.
    Stage k solves (I/(gamma h) - J) U_k = f(T_k, Y_k) + sum_j c_kj U_j / h + gamma_k h f_t
    with J = [[0, 1], [a_y, a_yd]].
    """
    a0, a_y, a_yd, a_t = d
    r = 1.0 / h
    g = 2.0 * r  # 1 / (gamma h), gamma = 1/2
    w22 = g - a_yd
    det = g * w22 - a_y
    if not det > 0.0:
        return None
    inv = 1.0 / det
    # Stage 1 (T = t, Y = y0), gamma_1 = 1/2.
    b1, b2 = yd, a0 + 0.5 * h * a_t
    u1y, u1v = (w22 * b1 + b2) * inv, (g * b2 + a_y * b1) * inv
    # Stage 2: the same point (alpha_21 = 0), c_21 = 4, gamma_2 = 3/2.
    b1, b2 = yd + 4.0 * r * u1y, a0 + 4.0 * r * u1v + 1.5 * h * a_t
    u2y, u2v = (w22 * b1 + b2) * inv, (g * b2 + a_y * b1) * inv
    # Stage 3: Y = y0 + 2 U1 at T = t + h; c_31 = 1, c_32 = -1, gamma_3 = 0.
    y3, v3 = y + 2.0 * u1y, yd + 2.0 * u1v
    f3 = acceleration(p, t + h, y3, v3, v, F_ext)
    b1, b2 = v3 + r * (u1y - u2y), f3 + r * (u1v - u2v)
    u3y, u3v = (w22 * b1 + b2) * inv, (g * b2 + a_y * b1) * inv
    # Stage 4: Y = y0 + 2 U1 + U3 (the embedded order-2 solution) at T = t + h;
    # c_41 = 1, c_42 = -1, c_43 = -8/3, gamma_4 = 0.
    y4, v4 = y3 + u3y, v3 + u3v
    f4 = acceleration(p, t + h, y4, v4, v, F_ext)
    b1 = v4 + r * (u1y - u2y - 8.0 / 3.0 * u3y)
    b2 = f4 + r * (u1v - u2v - 8.0 / 3.0 * u3v)
    u4y, u4v = (w22 * b1 + b2) * inv, (g * b2 + a_y * b1) * inv
    # Solution y0 + 2 U1 + U3 + U4 (order 3); the error estimate is U4.
    return y4 + u4y, v4 + u4v, u4y, u4v


def rodas3_step(
    p: PlantParams, t: float, y: float, y_dot: float, v: float, F_ext: float, h: float
) -> tuple[float, float, float, float]:
    """One RODAS3 step of length ``h``: (y1, yd1, err_y, err_yd), err = order 3 - order 2."""
    out = _stages(p, t, y, y_dot, v, F_ext, h, acceleration_partials(p, t, y, y_dot, v, F_ext))
    if out is None:
        raise IntegrationError(
            f"the RODAS3 iteration matrix is singular at t = {t!r} s, h = {h!r} s"
        )
    return out


def _check(name: str, value: float, positive: bool) -> None:
    ok = value > 0.0 if positive else value >= 0.0
    if not (ok and not math.isnan(value)):
        raise ParameterError(name, value, "a value > 0" if positive else "a value >= 0")


def integrate_adaptive(
    p: PlantParams,
    state: PlantState,
    v: float,
    F_ext: float,
    dt: float,
    h_max: float,
    rtol: float = RTOL,
    atol: float = ATOL,
    atol_v: float = ATOL_V,
    h0: float | None = None,
    v_dot: float = 0.0,
    F_dot: float = 0.0,
) -> tuple[PlantState, StepStats]:
    """Advance the plant, eq (1)-(6), by ``dt`` with error-controlled RODAS3 sub-steps.

    v and F_ext are held over [t, t + dt], or (``v_dot``, ``F_dot`` not both 0) vary
    linearly from their values at state.t at those rates (``plant.Ramp``); m(t) varies.
    Each sub-step is at most
    ``h_max``; it is accepted when the embedded error estimate (e_y, e_yd)
    satisfies sqrt(((e_y/s_y)^2 + (e_yd/s_yd)^2)/2) <= 1 with
    s_y = atol + rtol max(|y|, |y_new|) and s_yd = atol_v + rtol max(|yd|, |yd_new|),
    and, near yd = 0, the Jacobian-change bound (module docstring) holds.
    ``h0`` is the first sub-step to try (default min(dt, h_max)); pass the
    returned ``StepStats.h_next`` to the next call. Raises MassError (m(t) <= 0
    at a stage time, the end of the interval included) or IntegrationError; the
    given state is never modified.
    """
    _check_all(h_max, rtol, atol, atol_v, h0)
    if not dt > 0.0:
        return state, StepStats(h_max if h0 is None else h0, 0, 0, 0, 0)
    t, y, yd = state
    y1, yd1, *stats = _adaptive(p, t, y, yd, v, F_ext, dt, h_max, rtol, atol, atol_v, h0,
                                v_dot, F_dot)
    return PlantState(t + dt, y1, yd1), StepStats(*stats)


def _check_all(h_max: float, rtol: float, atol: float, atol_v: float,
               h0: float | None) -> None:
    """The arguments of ``integrate_adaptive``: raise ParameterError naming the first bad."""
    if not (h_max > 0.0 and rtol >= 0.0 and atol > 0.0 and atol_v > 0.0):
        _check("h_max", h_max, positive=True)
        _check("rtol", rtol, positive=False)
        _check("atol", atol, positive=True)
        _check("atol_v", atol_v, positive=True)
    if h0 is not None and not h0 > 0.0:
        _check("h0", h0, positive=True)


def _adaptive(
    p: PlantParams, t: float, y: float, yd: float, v: float, F_ext: float, dt: float,
    h_max: float, rtol: float, atol: float, atol_v: float, h0: float | None, v_dot: float,
    F_dot: float,
) -> tuple[float, float, float, int, int, int, int]:
    """The sub-steps of ``integrate_adaptive`` (dt > 0, arguments checked) on plain numbers:
    (y, yd at t + dt, h_next, steps, rejected, f_evals, jac_evals)."""
    t_end = t + dt
    state_t = t
    h = min(h_max, dt if h0 is None else h0)
    h_next = 0.0
    steps = rejected = singular = jac = 0
    rejected_here = False
    near = 20.0 * p.v_eps  # beyond it the regularised sgn(yd) is flat (sech^2 < 2e-17)
    inputs = ramp(t, v, F_ext, v_dot, F_dot)
    vh, fh = v, F_ext  # the inputs at the end of the sub-step
    d = acceleration_partials(p, t, y, yd, v, F_ext)
    if inputs is not None:
        d = _with_rates(p, t, d, inputs)
    jac += 1
    while True:
        remaining = t_end - t
        # Land on t_end when it is within reach (1 % slack, never past h_max, or t + h
        # rounding onto it).
        last = (h >= remaining * (1.0 - 1e-6) or (1.01 * h >= remaining and remaining <= h_max)
                or t + h >= t_end)
        hh = remaining if last else h
        if not hh > 0.0:  # t + dt rounds to t (dt below t's resolution): one sub-step of dt
            hh = dt
        if inputs is not None:
            vh, fh = inputs.at(t + hh)
        out = _stages(p, t, y, yd, vh, fh, hh, d)
        d1 = None
        kappa = 0.0
        if out is None:
            singular += 1
            err2 = math.inf
        else:
            y1, yd1, e_y, e_v = out
            # Scales atol + rtol max(|x|, |x_new|), without builtin calls (the hot path).
            ay, ay1, av, av1 = abs(y), abs(y1), abs(yd), abs(yd1)
            q_y = e_y / (atol + rtol * (ay if ay > ay1 else ay1))
            q_v = e_v / (atol_v + rtol * (av if av > av1 else av1))
            err2 = 0.5 * (q_y * q_y + q_v * q_v)  # the squared error norm
            if err2 <= 1.0 and (yd * yd1 <= 0.0 or -near < yd < near or -near < yd1 < near):
                # Across the friction's transition the Jacobian can change within a step
                # by far more than the error estimate sees: bound gamma h |delta a_yd|.
                d1 = acceleration_partials(p, t + hh, y1, yd1, vh, fh)
                if inputs is not None:
                    d1 = _with_rates(p, t + hh, d1, inputs)
                jac += 1
                kappa = 0.5 * hh * abs(d1[2] - d[2])
                if kappa > _KAPPA:
                    err2 = (kappa / _KAPPA) ** 3  # reject; h shrinks by ~sqrt(_KAPPA/kappa)
                    d1 = None
        if err2 <= 1.0:
            steps += 1
            # fac = safety / err^(1/3): the local error of the order-2 estimate is O(h^3).
            fac = _SAFETY * err2 ** (-1.0 / 6.0) if err2 > 0.0 else _FAC_MAX
            fac_max = 1.0 if rejected_here else _FAC_MAX
            fac = _FAC_MIN if fac < _FAC_MIN else (fac_max if fac > fac_max else fac)
            h_new = hh * fac
            if kappa > 0.0:  # keep the next step within the Jacobian-change bound too
                h_new = min(h_new, hh * _SAFETY * math.sqrt(_KAPPA / kappa))
            if last and fac >= 1.0:
                h_new = max(h_new, h)  # the last step was cut to the end: keep the guess
            if h_new > h_max:
                h_new = h_max
            if steps == 1:
                h_next = h_new  # the next call starts after an input jump, as this one did
            if last:
                f_evals = jac + 2 * (steps + rejected - singular)
                return y1, yd1, h_next, steps, rejected, f_evals, jac
            t += hh
            y, yd = y1, yd1
            h = h_new
            rejected_here = False
            if d1 is None:
                d = acceleration_partials(p, t, y, yd, vh, fh)
                if inputs is not None:
                    d = _with_rates(p, t, d, inputs)
                jac += 1
            else:
                d = d1
        else:
            rejected += 1
            rejected_here = True
            if err2 < math.inf:
                h = hh * max(_FAC_MIN, _SAFETY * err2 ** (-1.0 / 6.0))
            else:  # not finite, or the iteration matrix is singular
                h = 0.25 * hh
            h_min = 1e-14 * max(1.0, abs(t_end))
            if h < h_min:
                raise IntegrationError(
                    f"the plant sub-step fell below {h_min!r} s at t = {t!r} s "
                    f"(y = {y!r} m, y_dot = {yd!r} m/s, v = {vh!r} V, F_ext = {fh!r} N): "
                    "the state or the inputs are not finite, or the tolerances are too tight"
                )
        if steps + rejected > _MAX_STEPS:
            raise IntegrationError(
                f"more than {_MAX_STEPS} plant sub-steps in [{state_t!r}, {t_end!r}] s; "
                "loosen rtol/atol/atol_v or shorten the communication step"
            )


def _with_rates(p: PlantParams, t: float, d: tuple[float, float, float, float],
                inputs: Ramp) -> tuple[float, float, float, float]:
    """The partials ``d`` with the inputs' rates added to d a / d t (total time derivative
    at fixed (y, yd))."""
    return d[0], d[1], d[2], d[3] + inputs.accel_rate(p, t)


def check_numerics(h_int: float, integrator: int, tolerance: float) -> None:
    """The plant's numerical parameters (those of ``plant_step``): ``h_int`` a finite
    value > 0, ``integrator`` RK4 or RODAS3, ``tolerance`` in (0, 1); raises
    ParameterError naming the first that is not."""
    if not (isinstance(h_int, (int, float)) and math.isfinite(h_int) and h_int > 0.0):
        raise ParameterError("h_int", h_int, "a finite value > 0")
    if isinstance(integrator, bool) or integrator not in (RK4, RODAS3):
        raise ParameterError("integrator", integrator, f"{RK4} (RK4) or {RODAS3} (RODAS3)")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance)
            and 0.0 < tolerance < 1.0):
        raise ParameterError("tolerance", tolerance, "a value in (0, 1)")


def plant_step(
    p: PlantParams,
    state: PlantState,
    v: float,
    F_ext: float,
    dt: float,
    h_int: float,
    integrator: int = RODAS3,
    tolerance: float = RTOL,
    h0: float | None = None,
    v_dot: float = 0.0,
    F_dot: float = 0.0,
) -> tuple[PlantState, float | None]:
    """One communication step of the plant over [t, t + dt], v and F_ext held, or varying
    linearly at the rates ``v_dot``, ``F_dot`` from t (the FMU's input derivatives).

    The mass is checked over the whole step first (``check_mass``: refused whole,
    before any sub-step). ``integrator`` RODAS3: ``integrate_adaptive`` with sub-steps
    of at most ``h_int``, rtol = ``tolerance``, atol = 0.01 ``tolerance`` (m) and
    atol_v = ``tolerance`` (m/s), starting with the sub-step ``h0``; RK4: equal RK4
    sub-steps of at most h_int and ``stable_substep`` (``integrate``). Returns the
    state at t + dt and the first sub-step to try in the next step (None for RK4).
    These are the PMLMPlant parameters of the same names and defaults.
    """
    t = state.t
    y, y_dot, h_next = plant_step_values(p, t, state.y, state.y_dot, v, F_ext, dt, h_int,
                                         integrator, tolerance, h0, v_dot, F_dot)
    return (PlantState(t + dt, y, y_dot) if dt > 0.0 else state), h_next


def plant_step_values(
    p: PlantParams,
    t: float,
    y: float,
    y_dot: float,
    v: float,
    F_ext: float,
    dt: float,
    h_int: float,
    integrator: int = RODAS3,
    tolerance: float = RTOL,
    h0: float | None = None,
    v_dot: float = 0.0,
    F_dot: float = 0.0,
) -> tuple[float, float, float | None]:
    """``plant_step`` from (t, y, y_dot) on plain numbers (the plant FMU's doStep): y and
    y_dot at t + dt (unchanged if dt is not > 0) and the first sub-step to try next (None
    for RK4)."""
    check_mass(p, t, t + dt)
    if integrator == RODAS3:
        atol = 0.01 * tolerance
        _check_all(h_int, tolerance, atol, tolerance, h0)
        if not dt > 0.0:
            return y, y_dot, h_int if h0 is None else h0
        y, y_dot, h_next, *_ = _adaptive(p, t, y, y_dot, v, F_ext, dt, h_int, tolerance,
                                         atol, tolerance, h0, v_dot, F_dot)
        return y, y_dot, h_next
    if integrator == RK4:
        new = integrate(p, PlantState(t, y, y_dot), v, F_ext, dt, h_int, v_dot, F_dot)
        return new.y, new.y_dot, None
    raise ParameterError("integrator", integrator, f"{RK4} (RK4) or {RODAS3} (RODAS3)")
