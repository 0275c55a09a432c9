"""The PMLM plant, eq (1)-(6), its partial derivatives and its explicit RK4 integrator.

The error-controlled Rosenbrock integrator that uses the partials is in ``integrator``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from .errors import MassError
from .params import PlantParams


class Ramp(NamedTuple):
    """The plant's inputs over one communication step from ``t0``, varying linearly:
    v(t) = v + v_dot (t - t0), F_ext(t) = F_ext + F_dot (t - t0).

    FMI 2.0 input derivatives of order 1 (fmi2SetRealInputDerivatives, canInterpolateInputs);
    the one place where the integrators get a time-dependent input. Without rates
    (both 0) the integrators hold v and F_ext and never build a Ramp.
    """

    t0: float
    v: float
    F_ext: float
    v_dot: float
    F_dot: float

    def at(self, t: float) -> tuple[float, float]:
        """(v, F_ext) at time t."""
        s = t - self.t0
        return self.v + self.v_dot * s, self.F_ext + self.F_dot * s

    def accel_rate(self, p: PlantParams, t: float) -> float:
        """d a / d t from the inputs alone, eq (1)/(6): (kf v_dot / R + F_dot) / m(t)."""
        return (p.kf * self.v_dot / p.R + self.F_dot) / mass(p, t)


def ramp(t0: float, v: float, F_ext: float, v_dot: float, F_dot: float) -> Ramp | None:
    """The inputs of a step from t0 as a Ramp, or None if both rates are 0 (held)."""
    if v_dot == 0.0 and F_dot == 0.0:
        return None
    return Ramp(t0, v, F_ext, v_dot, F_dot)


class PlantState(NamedTuple):
    """Plant state at time ``t``: position ``y`` (m) and velocity ``y_dot`` (m/s)."""

    t: float
    y: float
    y_dot: float


def _mass_at(p: PlantParams, t: float) -> float:
    """m(t) = m + dm_amp*sin(dm_freq*t) (Sec. V-A), unchecked (NaN at an infinite t, as C's
    sin gives)."""
    try:
        s = math.sin(p.dm_freq * t)
    except ValueError:  # sin(+-inf)
        s = math.nan
    return p.m + p.dm_amp * s


def mass(p: PlantParams, t: float) -> float:
    """Actual mass m(t) = m + dm_amp*sin(dm_freq*t) (Sec. V-A); raises MassError if <= 0."""
    m_t = _mass_at(p, t)
    if not m_t > 0.0:
        raise MassError(t, m_t)
    return m_t


_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi


def check_mass(p: PlantParams, t0: float, t1: float) -> None:
    """Raise MassError if m(t) = m + dm_amp sin(dm_freq t) (Sec. V-A) is not positive
    somewhere on [t0, t1]: at its lowest point there (an end, or a trough of the sine).

    The first of t0, t1, the trough with the least value is the one reported (as
    ``min`` picks it)."""
    a, w = p.dm_amp, p.dm_freq
    t_low, m_low = t0, _mass_at(p, t0)
    m_t = _mass_at(p, t1)
    if m_t < m_low:
        t_low, m_low = t1, m_t
    if a != 0.0 and w > 0.0:
        trough = -_HALF_PI if a > 0.0 else _HALF_PI  # where a sin(w t) is lowest
        x = (w * t0 - trough) / _TWO_PI
        k = math.ceil(x) if math.isfinite(x) else x  # C's ceil: NaN, +-inf kept
        t_tr = (trough + _TWO_PI * k) / w
        if t_tr <= t1:
            m_t = _mass_at(p, t_tr)
            if m_t < m_low:
                t_low, m_low = t_tr, m_t
    if not m_low > 0.0:
        raise MassError(t_low, m_low)


def friction_force(p: PlantParams, y_dot: float) -> float:
    """Stribeck friction, eq (3) corrected: (fc + (fs-fc) exp(-(yd/vs)^2)) sgn(yd) + fv yd.

    The paper puts fv*yd inside the bracket multiplied by sign(yd), which makes
    viscous friction drive the motion for yd < 0; here it always opposes it.
    sgn(yd) is regularised as tanh(yd / v_eps).
    """
    r = y_dot / p.vs
    coulomb = p.fc + (p.fs - p.fc) * math.exp(-r * r)
    return coulomb * math.tanh(y_dot / p.v_eps) + p.fv * y_dot


def ripple_force(p: PlantParams, y: float) -> float:
    """Force ripple, eq (4): A1 sin(w y) + A2 sin(3 w y) + A3 sin(5 w y)."""
    wy = p.w * y
    return p.A1 * math.sin(wy) + p.A2 * math.sin(3.0 * wy) + p.A3 * math.sin(5.0 * wy)


def acceleration(
    p: PlantParams, t: float, y: float, y_dot: float, v: float, F_ext: float
) -> float:
    """Acceleration, eq (1)/(6).

    ydd = (kf v - kf ke yd - R (F_fric + F_ripple - F_ext)) / (R m(t)).
    """
    d = friction_force(p, y_dot) + ripple_force(p, y) - F_ext  # eq (2) plus F_ext
    kf, R = p.kf, p.R
    return (kf * v - kf * p.ke * y_dot - R * d) / (R * mass(p, t))


def acceleration_partials(
    p: PlantParams, t: float, y: float, y_dot: float, v: float, F_ext: float
) -> tuple[float, float, float, float]:
    """Acceleration, eq (1)/(6), and its analytic partials: (a, a_y, a_yd, a_t).

    a_y = d a / d y (1/s2), a_yd = d a / d yd (1/s), a_t = d a / d t (m/s3) at
    fixed (y, yd). With a = N / (R m(t)), N = kf v - kf ke yd - R (F_fric + F_ripple - F_ext):
    a_y = -F_ripple'(y) / m(t), a_yd = -(kf ke + R F_fric'(yd)) / (R m(t)) and
    a_t = -a m'(t) / m(t). F_fric' includes the regularised sign's slope
    (1 - tanh^2) / v_eps, which is fs / v_eps at rest: the stiff mode.
    Raises MassError if m(t) <= 0.
    """
    m_t = mass(p, t)
    wy = p.w * y
    ripple = p.A1 * math.sin(wy) + p.A2 * math.sin(3.0 * wy) + p.A3 * math.sin(5.0 * wy)
    d_ripple = p.w * (
        p.A1 * math.cos(wy) + 3.0 * p.A2 * math.cos(3.0 * wy) + 5.0 * p.A3 * math.cos(5.0 * wy)
    )
    r = y_dot / p.vs
    stribeck = (p.fs - p.fc) * math.exp(-r * r)
    coulomb = p.fc + stribeck
    sgn = math.tanh(y_dot / p.v_eps)
    fric = coulomb * sgn + p.fv * y_dot
    d_fric = -2.0 * r / p.vs * stribeck * sgn + coulomb * (1.0 - sgn * sgn) / p.v_eps + p.fv
    rm = p.R * m_t
    a = (p.kf * v - p.kf * p.ke * y_dot - p.R * (fric + ripple - F_ext)) / rm
    m_dot = p.dm_amp * p.dm_freq * math.cos(p.dm_freq * t)
    return a, -d_ripple / m_t, -(p.kf * p.ke + p.R * d_fric) / rm, -a * m_dot / m_t


def force_slopes(p: PlantParams, y: float, y_dot: float) -> tuple[float, float]:
    """(d F_fric / d y_dot, d F_ripple / d y) of eq (3)-(4), read off the partials of
    ``acceleration_partials`` (where they are written once): a_y = -F_ripple'/m and
    a_yd = -(kf ke + R F_fric')/(R m) at t = 0 (the slopes do not depend on t or m)."""
    _, a_y, a_yd, _ = acceleration_partials(p, 0.0, y, y_dot, 0.0, 0.0)
    m0 = mass(p, 0.0)
    return -(a_yd * p.R * m0 + p.kf * p.ke) / p.R, -a_y * m0


def plant_rates(
    p: PlantParams, t: float, y: float, y_dot: float, v: float, F_ext: float,
    v_dot: float = 0.0, F_dot: float = 0.0,
) -> tuple[float, float, float, float, float, float]:
    """Time derivatives of the plant's outputs at (t, y, y_dot) with the inputs v, F_ext
    changing at the rates v_dot, F_dot: (y', y_dot', y_ddot', F_fric', F_ripple', m').

    y' = y_dot, y_dot' = a (eq 1/6), a' = a_y y_dot + a_yd a + a_t (+ the inputs' rates),
    F_fric' = F_fric'(y_dot) a, F_ripple' = F_ripple'(y) y_dot, m' = dm_amp dm_freq
    cos(dm_freq t). Raises MassError if m(t) <= 0.
    """
    a, a_y, a_yd, a_t = acceleration_partials(p, t, y, y_dot, v, F_ext)
    if v_dot != 0.0 or F_dot != 0.0:
        a_t += Ramp(t, v, F_ext, v_dot, F_dot).accel_rate(p, t)
    f_fric, f_ripple = force_slopes(p, y, y_dot)
    m_dot = p.dm_amp * p.dm_freq * math.cos(p.dm_freq * t)
    return y_dot, a, a_y * y_dot + a_yd * a + a_t, f_fric * a, f_ripple * y_dot, m_dot


def rk4_step(
    p: PlantParams, t: float, y: float, y_dot: float, v: float, F_ext: float, h: float,
    inputs: Ramp | None = None,
) -> tuple[float, float]:
    """One classical RK4 step of length ``h`` with v and F_ext held (zero-order hold), or
    (``inputs`` given) v and F_ext of the ramp at each stage's time."""
    if inputs is None:
        v0 = vm = v1 = v
        f0 = fm = f1 = F_ext
    else:
        (v0, f0), (vm, fm), (v1, f1) = (inputs.at(t), inputs.at(t + 0.5 * h),
                                        inputs.at(t + h))
    a1 = acceleration(p, t, y, y_dot, v0, f0)
    y2, yd2 = y + 0.5 * h * y_dot, y_dot + 0.5 * h * a1
    a2 = acceleration(p, t + 0.5 * h, y2, yd2, vm, fm)
    y3, yd3 = y + 0.5 * h * yd2, y_dot + 0.5 * h * a2
    a3 = acceleration(p, t + 0.5 * h, y3, yd3, vm, fm)
    y4, yd4 = y + h * yd3, y_dot + h * a3
    a4 = acceleration(p, t + h, y4, yd4, v1, f1)
    y_new = y + h / 6.0 * (y_dot + 2.0 * yd2 + 2.0 * yd3 + yd4)
    yd_new = y_dot + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return y_new, yd_new


def stable_substep(p: PlantParams, t: float) -> float:
    """Largest RK4 step that is stable at rest: 2.5 / lambda (RK4's limit is 2.785).

    At yd = 0 the regularised friction tanh(yd/v_eps) acts as a viscous term of
    slope fs/v_eps, so lambda = (fs/v_eps + fv + kf ke/R) / m(t): about 5.7e4 1/s
    (a 44 us step) with Table 1 and v_eps = 1e-4 m/s.
    """
    lam = (p.fs / p.v_eps + p.fv + p.kf * p.ke / p.R) / mass(p, t)
    return 2.5 / lam


def integrate(
    p: PlantParams, state: PlantState, v: float, F_ext: float, dt: float, h_int: float,
    v_dot: float = 0.0, F_dot: float = 0.0,
) -> PlantState:
    """Advance the plant by ``dt`` with equal RK4 sub-steps.

    The communication step ``dt`` is never the integration step: any dt > 0 is
    split into n = ceil(dt / h) sub-steps, h = min(h_int, stable_substep).
    v and F_ext are held, or vary at the rates ``v_dot``, ``F_dot`` from state.t (Ramp).
    """
    inputs = ramp(state.t, v, F_ext, v_dot, F_dot)
    if not dt > 0.0:
        return state
    h_max = min(h_int, stable_substep(p, state.t))
    n = max(1, math.ceil(dt / h_max - 1e-9))
    h = dt / n
    t, y, yd = state
    for i in range(n):
        y, yd = rk4_step(p, t + i * h, y, yd, v, F_ext, h, inputs)
    return PlantState(state.t + dt, y, yd)
