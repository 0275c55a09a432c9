"""The robust bounded controller, eq (25), in transformed or plain coordinates."""

from __future__ import annotations

import math
from typing import NamedTuple

from .params import ControllerParams
from .plant import force_slopes, friction_force, ripple_force
from .transform import accel_to_x, to_x, vel_to_x

#: h_stable when the sampled loop has no stability limit (s).
H_STABLE_MAX = 1.0


class ControlOutput(NamedTuple):
    """What the controller computes at one instant."""

    v: float  #: applied voltage (V), after the optional limit v_max
    tau: float  #: the unlimited control law eq (25) (V)
    e: float  #: tracking error y - y_ref (m)
    x: float  #: transformed position (eq 8; = y for the baseline)
    x_ref: float  #: transformed reference (eq 9; = y_ref for the baseline)
    rho: float  #: uncertainty bound, eq (22)
    h_stable: float  #: largest stable zero-order-hold step at this state (s)


def rho_bound(
    cp: ControllerParams, g: float, q: float, x: float, x_dot: float, a_ref: float
) -> float:
    """Bound rho >= |Phi| of eq (22)-(23) from dM_max and F_max.

    rho = Rn dM_max g/kfn |xdd_d - S ed| + 2 Rn dM_max g |x| xd^2/(kfn q) + Rn F_max/kfn
    with g = L/(pi q), q = 1 + x^2 (constrained) or g = q = 1, x = 0 (baseline);
    ``a_ref`` is xdd_d - S ed. C has no mass in it, so dC = 0. See docs/design.md,
    section 'Controller and rho'.
    """
    r = cp.R_n / cp.kf_n
    return r * (
        cp.dM_max * g * abs(a_ref)
        + 2.0 * cp.dM_max * g * abs(x) * x_dot * x_dot / q
        + cp.F_max
    )


def inertia(R: float, m: float, kf: float, g: float) -> float:
    """H of the transformed model, eq (15): R m L / (kf pi (1 + x^2)) = (R/kf) m g with
    g = dy/dx = L / (pi (1 + x^2)) (g = 1 without the transformation). Plain
    arithmetic, so it also takes numpy arrays."""
    return R / kf * m * g


def damping(ke: float, g: float) -> float:
    """C of the transformed model, eq (15): ke L / (pi (1 + x^2)) = ke g."""
    return ke * g


def h_stable(cp: ControllerParams, Hn: float, Cn: float, rho: float) -> float:
    """Largest stable zero-order-hold step at the current state.

    Velocity loop of eq (14)+(25) with v held over h: the plant relaxes at rate
    a = Cn/Hn (= ke kf/(R m), the back-EMF), the held control feeds back the
    velocity error with rate b = (Kv + gamma rho^2)/Hn + S. The exact
    discretisation is stable while h < ln((b + a)/(b - a))/a (~ 2/b for b >> a;
    exactly 2/b for a = 0); for b <= a there is no limit and H_STABLE_MAX is
    returned. If an intermediate is not finite (rho or the state overflowed) the
    result is 0.0, the safe side: no step is known to be stable.
    See docs/design.md, section 'Sampled-data stability near the bound'.
    """
    if not Hn > 0.0:  # also NaN; Hn underflows to 0 when x overflows
        return 0.0
    a = Cn / Hn
    b = (cp.Kv + cp.gamma * rho * rho) / Hn + cp.S
    if not (math.isfinite(a) and math.isfinite(b)):
        return 0.0
    if b <= a:
        return H_STABLE_MAX
    h = math.log((b + a) / (b - a)) / a if a > 0.0 else 2.0 / b
    return min(H_STABLE_MAX, h) if math.isfinite(h) else 0.0


def control(
    cp: ControllerParams,
    y: float,
    y_dot: float,
    y_ref: float,
    y_ref_dot: float,
    y_ref_ddot: float,
) -> ControlOutput:
    """Control law eq (25) with the nominal H, C, F of eq (15) at the measured state.

    tau = Hn(xdd_d - S ed) + Cn(xd_d - S e) + Fn - Kp e - Kv ed - gamma (ed + S e) rho^2

    Constrained: x = tan(...) of eq (8), H = R m L/(kf pi (1+x^2)), C = ke L/(pi (1+x^2)),
    F = (R/kf) d - 2 R m L x xd^2/(kf pi (1+x^2)^2). Baseline (``constrained`` False):
    x = y, H = R m/kf, C = ke, F = (R/kf) d. d is the nominal friction plus ripple
    at the measured state. Raises BoundError if y or y_ref is outside the bounds
    (constrained only).
    """
    nom = cp.nominal
    constrained = cp.constrained
    if constrained:
        lo, hi = cp.y_min, cp.y_max
        x = to_x(y, lo, hi, "y")
        xd = vel_to_x(x, y_dot, lo, hi)
        xr = to_x(y_ref, lo, hi, "y_ref")
        xrd = vel_to_x(xr, y_ref_dot, lo, hi)
        xrdd = accel_to_x(xr, xrd, y_ref_dot, y_ref_ddot, lo, hi)
        q = 1.0 + x * x
        g = cp.L / (math.pi * q)
    else:
        x, xd, xr, xrd, xrdd = y, y_dot, y_ref, y_ref_dot, y_ref_ddot
        q = g = 1.0
    e = x - xr
    ed = xd - xrd
    R_n, kf_n, m_n, S = cp.R_n, cp.kf_n, cp.m_n, cp.S
    r = R_n / kf_n
    Hn = inertia(R_n, m_n, kf_n, g)
    Cn = damping(cp.ke_n, g)
    d_n = friction_force(nom, y_dot) + ripple_force(nom, y)
    curvature = 2.0 * r * m_n * g * x * xd * xd / q if constrained else 0.0
    Fn = r * d_n - curvature
    a_ref = xrdd - S * ed
    s = ed + S * e
    rho = rho_bound(cp, g, q, x if constrained else 0.0, xd, a_ref)
    tau = (
        Hn * a_ref
        + Cn * (xrd - S * e)
        + Fn
        - cp.Kp * e
        - cp.Kv * ed
        - cp.gamma * s * rho * rho
    )
    v = tau
    v_max = cp.v_max
    if v_max > 0.0:
        v = max(-v_max, min(v_max, tau))
    return ControlOutput(v, tau, y - y_ref, x, xr, rho, h_stable(cp, Hn, Cn, rho))


def control_rates(
    cp: ControllerParams,
    y: float,
    y_dot: float,
    y_ref: float,
    y_ref_dot: float,
    y_ref_ddot: float,
    d_y: float,
    d_y_dot: float,
    d_y_ref: float,
    d_y_ref_dot: float,
    d_y_ref_ddot: float,
    base: ControlOutput | None = None,
) -> ControlOutput:
    """Time derivatives of every output of ``control``, eq (25), by the chain rule.

    d_* are the time derivatives of the inputs (d_y is y's rate: along a trajectory,
    y_dot; d_y_dot, y's acceleration; and so on); each output's rate is the sum of its
    analytic partials times them. Where eq (25) is not differentiable (v at the limit
    v_max, |.| in rho at 0, h_stable at its cap) the rate is the one of the branch
    ``control`` takes. ``base``: ``control``'s output at the same point if the caller
    has it (else computed here). Raises BoundError as ``control`` does.
    """
    if base is None:  # the branches control takes, and its rho
        base = control(cp, y, y_dot, y_ref, y_ref_dot, y_ref_ddot)
    nom = cp.nominal
    if cp.constrained:
        lo, hi = cp.y_min, cp.y_max
        c = math.pi / (hi - lo)
        x = to_x(y, lo, hi, "y")
        xd = vel_to_x(x, y_dot, lo, hi)
        xr = to_x(y_ref, lo, hi, "y_ref")
        xrd = vel_to_x(xr, y_ref_dot, lo, hi)
        xrdd = accel_to_x(xr, xrd, y_ref_dot, y_ref_ddot, lo, hi)
        dx = vel_to_x(x, d_y, lo, hi)  # dx/dy = (pi/L)(1 + x^2)
        dxd = accel_to_x(x, dx, y_dot, d_y_dot, lo, hi)  # d/dt of (pi/L)(1 + x^2) yd
        dxr = vel_to_x(xr, d_y_ref, lo, hi)
        dxrd = accel_to_x(xr, dxr, y_ref_dot, d_y_ref_dot, lo, hi)
        qr = 1.0 + xr * xr
        dxrdd = c * (2.0 * xr * dxr * y_ref_ddot + qr * d_y_ref_ddot
                     + 2.0 * (dxr * xrd * y_ref_dot + xr * dxrd * y_ref_dot
                              + xr * xrd * d_y_ref_dot))
        q = 1.0 + x * x
        dq = 2.0 * x * dx
        g = cp.L / (math.pi * q)
        dg = -g * dq / q
    else:
        x, xd, xr, xrd, xrdd = y, y_dot, y_ref, y_ref_dot, y_ref_ddot
        dx, dxd, dxr, dxrd, dxrdd = d_y, d_y_dot, d_y_ref, d_y_ref_dot, d_y_ref_ddot
        q = g = 1.0
        dq = dg = 0.0
    e, de = x - xr, dx - dxr
    ed, ded = xd - xrd, dxd - dxrd
    r = cp.R_n / cp.kf_n
    Hn, dHn = inertia(cp.R_n, cp.m_n, cp.kf_n, g), inertia(cp.R_n, cp.m_n, cp.kf_n, dg)
    Cn, dCn = damping(cp.ke_n, g), damping(cp.ke_n, dg)
    f_fric, f_ripple = force_slopes(nom, y, y_dot)
    dd_n = f_fric * d_y_dot + f_ripple * d_y
    if cp.constrained:
        k = 2.0 * r * cp.m_n
        dcurv = k * (dg * x * xd * xd / q + g * dx * xd * xd / q + 2.0 * g * x * xd * dxd / q
                     - g * x * xd * xd * dq / (q * q))
    else:
        dcurv = 0.0
    dFn = r * dd_n - dcurv
    a_ref = xrdd - cp.S * ed
    da_ref = dxrdd - cp.S * ded
    s, ds = ed + cp.S * e, ded + cp.S * de
    xb, dxb = (x, dx) if cp.constrained else (0.0, 0.0)
    rho = base.rho
    ax, sx = abs(xb), (1.0 if xb > 0.0 else -1.0 if xb < 0.0 else 0.0)
    sa = 1.0 if a_ref > 0.0 else -1.0 if a_ref < 0.0 else 0.0
    drho = r * cp.dM_max * (
        dg * abs(a_ref) + g * sa * da_ref
        + 2.0 * (dg * ax * xd * xd / q + g * sx * dxb * xd * xd / q
                 + 2.0 * g * ax * xd * dxd / q - g * ax * xd * xd * dq / (q * q))
    )
    dtau = (
        dHn * a_ref + Hn * da_ref
        + dCn * (xrd - cp.S * e) + Cn * (dxrd - cp.S * de)
        + dFn
        - cp.Kp * de
        - cp.Kv * ded
        - cp.gamma * (ds * rho * rho + 2.0 * s * rho * drho)
    )
    dv = dtau
    if cp.v_max > 0.0 and not -cp.v_max <= base.tau <= cp.v_max:
        dv = 0.0
    return ControlOutput(dv, dtau, d_y - d_y_ref, dx, dxr, drho,
                         _h_stable_rate(cp, Hn, dHn, Cn, rho, drho))


def _h_stable_rate(cp: ControllerParams, Hn: float, dHn: float, Cn: float, rho: float,
                   drho: float) -> float:
    """d h_stable / d t for ``h_stable`` of (Hn, Cn, rho), with Cn/Hn constant in time
    (both scale with g)."""
    h = h_stable(cp, Hn, Cn, rho)
    if not 0.0 < h < H_STABLE_MAX:
        return 0.0
    a = Cn / Hn
    num = cp.Kv + cp.gamma * rho * rho
    b = num / Hn + cp.S
    db = 2.0 * cp.gamma * rho * drho / Hn - num * dHn / (Hn * Hn)
    if a > 0.0:
        return -2.0 * db / (b * b - a * a)  # d/db of ln((b + a)/(b - a))/a
    return -2.0 * db / (b * b)
