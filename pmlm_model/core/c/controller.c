/* Twin of pmlm_model/core/controller.py, eq (22)-(25): the same operations in the same
   order; Python's min(a, b) is `b < a ? b : a`, max(a, b) is `b > a ? b : a`. */
#include "controller.h"

/* export */
/* rho_bound: rho >= |Phi| of eq (22)-(23) from dM_max and F_max. */
pmlm_real pmlm_rho_bound(const pmlm_controller_params *cp, pmlm_real g, pmlm_real q,
                         pmlm_real x, pmlm_real x_dot, pmlm_real a_ref)
{
    pmlm_real r = cp->R_n / cp->kf_n;
    return r * (cp->dM_max * g * fabs(a_ref) + 2.0 * cp->dM_max * g * fabs(x) * x_dot * x_dot / q
                + cp->F_max);
}

/* inertia: H of eq (15), (R/kf) m g. */
pmlm_real pmlm_inertia(pmlm_real R, pmlm_real m, pmlm_real kf, pmlm_real g)
{
    return R / kf * m * g;
}

/* damping: C of eq (15), ke g. */
pmlm_real pmlm_damping(pmlm_real ke, pmlm_real g)
{
    return ke * g;
}

/* h_stable: the largest stable zero-order-hold step (0.0 if not finite). */
pmlm_real pmlm_h_stable(const pmlm_controller_params *cp, pmlm_real Hn, pmlm_real Cn,
                        pmlm_real rho)
{
    pmlm_real a, b, h;
    if (!(Hn > 0.0))
        return 0.0;
    a = Cn / Hn;
    b = (cp->Kv + cp->gamma * rho * rho) / Hn + cp->S;
    if (!(isfinite(a) && isfinite(b)))
        return 0.0;
    if (b <= a)
        return PMLM_H_STABLE_MAX;
    h = a > 0.0 ? log((b + a) / (b - a)) / a : 2.0 / b;
    return isfinite(h) ? (h < PMLM_H_STABLE_MAX ? h : PMLM_H_STABLE_MAX) : 0.0;
}

/* control, eq (25) with the nominal H, C, F of eq (15) at the measured state. */
pmlm_status pmlm_control(const pmlm_controller_params *cp, pmlm_real y, pmlm_real y_dot,
                         pmlm_real y_ref, pmlm_real y_ref_dot, pmlm_real y_ref_ddot,
                         pmlm_control_output *out, pmlm_error *err)
{
    pmlm_plant_params nom;
    int constrained = cp->constrained;
    pmlm_real x, xd, xr, xrd, xrdd, q, g, e, ed, R_n, kf_n, m_n, S, r, Hn, Cn, d_n, curvature;
    pmlm_real Fn, a_ref, s, rho, tau, v, v_max, lo_v;
    pmlm_controller_params_nominal(cp, &nom);
    if (constrained) {
        pmlm_real lo = cp->y_min, hi = cp->y_max;
        PMLM_CHECK(pmlm_to_x(y, lo, hi, "y", &x, err));
        xd = pmlm_vel_to_x(x, y_dot, lo, hi);
        PMLM_CHECK(pmlm_to_x(y_ref, lo, hi, "y_ref", &xr, err));
        xrd = pmlm_vel_to_x(xr, y_ref_dot, lo, hi);
        xrdd = pmlm_accel_to_x(xr, xrd, y_ref_dot, y_ref_ddot, lo, hi);
        q = 1.0 + x * x;
        g = pmlm_controller_params_L(cp) / (PMLM_PI * q);
    } else {
        x = y;
        xd = y_dot;
        xr = y_ref;
        xrd = y_ref_dot;
        xrdd = y_ref_ddot;
        q = g = 1.0;
    }
    e = x - xr;
    ed = xd - xrd;
    R_n = cp->R_n;
    kf_n = cp->kf_n;
    m_n = cp->m_n;
    S = cp->S;
    r = R_n / kf_n;
    Hn = pmlm_inertia(R_n, m_n, kf_n, g);
    Cn = pmlm_damping(cp->ke_n, g);
    d_n = pmlm_friction_force(&nom, y_dot) + pmlm_ripple_force(&nom, y);
    curvature = constrained ? 2.0 * r * m_n * g * x * xd * xd / q : 0.0;
    Fn = r * d_n - curvature;
    a_ref = xrdd - S * ed;
    s = ed + S * e;
    rho = pmlm_rho_bound(cp, g, q, constrained ? x : 0.0, xd, a_ref);
    tau = Hn * a_ref + Cn * (xrd - S * e) + Fn - cp->Kp * e - cp->Kv * ed - cp->gamma * s * rho * rho;
    v = tau;
    v_max = cp->v_max;
    if (v_max > 0.0) {
        lo_v = tau < v_max ? tau : v_max; /* min(v_max, tau) */
        v = lo_v > -v_max ? lo_v : -v_max; /* max(-v_max, ...) */
    }
    out->v = v;
    out->tau = tau;
    out->e = y - y_ref;
    out->x = x;
    out->x_ref = xr;
    out->rho = rho;
    out->h_stable = pmlm_h_stable(cp, Hn, Cn, rho);
    return PMLM_OK;
}

/* end export */

static pmlm_real pmlm_sign(pmlm_real z)
{
    return z > 0.0 ? 1.0 : z < 0.0 ? -1.0 : 0.0;
}

/* control_rates: the time derivatives of every output of control, by the chain rule. */
pmlm_status pmlm_control_rates(const pmlm_controller_params *cp, pmlm_real y, pmlm_real y_dot,
                               pmlm_real y_ref, pmlm_real y_ref_dot, pmlm_real y_ref_ddot,
                               pmlm_real d_y, pmlm_real d_y_dot, pmlm_real d_y_ref,
                               pmlm_real d_y_ref_dot, pmlm_real d_y_ref_ddot,
                               const pmlm_control_output *base, pmlm_control_output *out,
                               pmlm_error *err)
{
    pmlm_control_output own;
    pmlm_plant_params nom;
    pmlm_real x, xd, xr, xrd, xrdd, dx, dxd, dxr, dxrd, dxrdd, q, dq, g, dg;
    pmlm_real e, de, ed, ded, r, Hn, dHn, Cn, dCn, f_fric, f_ripple, dd_n, dcurv, dFn;
    pmlm_real a_ref, da_ref, s, ds, xb, dxb, rho, ax, sx, sa, drho, dtau, dv;
    if (base == NULL) {
        PMLM_CHECK(pmlm_control(cp, y, y_dot, y_ref, y_ref_dot, y_ref_ddot, &own, err));
        base = &own;
    }
    pmlm_controller_params_nominal(cp, &nom);
    if (cp->constrained) {
        pmlm_real lo = cp->y_min, hi = cp->y_max;
        pmlm_real c = PMLM_PI / (hi - lo), qr;
        PMLM_CHECK(pmlm_to_x(y, lo, hi, "y", &x, err));
        xd = pmlm_vel_to_x(x, y_dot, lo, hi);
        PMLM_CHECK(pmlm_to_x(y_ref, lo, hi, "y_ref", &xr, err));
        xrd = pmlm_vel_to_x(xr, y_ref_dot, lo, hi);
        xrdd = pmlm_accel_to_x(xr, xrd, y_ref_dot, y_ref_ddot, lo, hi);
        dx = pmlm_vel_to_x(x, d_y, lo, hi);
        dxd = pmlm_accel_to_x(x, dx, y_dot, d_y_dot, lo, hi);
        dxr = pmlm_vel_to_x(xr, d_y_ref, lo, hi);
        dxrd = pmlm_accel_to_x(xr, dxr, y_ref_dot, d_y_ref_dot, lo, hi);
        qr = 1.0 + xr * xr;
        dxrdd = c * (2.0 * xr * dxr * y_ref_ddot + qr * d_y_ref_ddot
                     + 2.0 * (dxr * xrd * y_ref_dot + xr * dxrd * y_ref_dot
                              + xr * xrd * d_y_ref_dot));
        q = 1.0 + x * x;
        dq = 2.0 * x * dx;
        g = pmlm_controller_params_L(cp) / (PMLM_PI * q);
        dg = -g * dq / q;
    } else {
        x = y;
        xd = y_dot;
        xr = y_ref;
        xrd = y_ref_dot;
        xrdd = y_ref_ddot;
        dx = d_y;
        dxd = d_y_dot;
        dxr = d_y_ref;
        dxrd = d_y_ref_dot;
        dxrdd = d_y_ref_ddot;
        q = g = 1.0;
        dq = dg = 0.0;
    }
    e = x - xr;
    de = dx - dxr;
    ed = xd - xrd;
    ded = dxd - dxrd;
    r = cp->R_n / cp->kf_n;
    Hn = pmlm_inertia(cp->R_n, cp->m_n, cp->kf_n, g);
    dHn = pmlm_inertia(cp->R_n, cp->m_n, cp->kf_n, dg);
    Cn = pmlm_damping(cp->ke_n, g);
    dCn = pmlm_damping(cp->ke_n, dg);
    PMLM_CHECK(pmlm_force_slopes(&nom, y, y_dot, &f_fric, &f_ripple, err));
    dd_n = f_fric * d_y_dot + f_ripple * d_y;
    if (cp->constrained) {
        pmlm_real k = 2.0 * r * cp->m_n;
        dcurv = k * (dg * x * xd * xd / q + g * dx * xd * xd / q + 2.0 * g * x * xd * dxd / q
                     - g * x * xd * xd * dq / (q * q));
    } else {
        dcurv = 0.0;
    }
    dFn = r * dd_n - dcurv;
    a_ref = xrdd - cp->S * ed;
    da_ref = dxrdd - cp->S * ded;
    s = ed + cp->S * e;
    ds = ded + cp->S * de;
    xb = cp->constrained ? x : 0.0;
    dxb = cp->constrained ? dx : 0.0;
    rho = base->rho;
    ax = fabs(xb);
    sx = pmlm_sign(xb);
    sa = pmlm_sign(a_ref);
    drho = r * cp->dM_max * (dg * fabs(a_ref) + g * sa * da_ref
                             + 2.0 * (dg * ax * xd * xd / q + g * sx * dxb * xd * xd / q
                                      + 2.0 * g * ax * xd * dxd / q
                                      - g * ax * xd * xd * dq / (q * q)));
    dtau = dHn * a_ref + Hn * da_ref + dCn * (xrd - cp->S * e) + Cn * (dxrd - cp->S * de) + dFn
           - cp->Kp * de - cp->Kv * ded - cp->gamma * (ds * rho * rho + 2.0 * s * rho * drho);
    dv = dtau;
    if (cp->v_max > 0.0 && !(-cp->v_max <= base->tau && base->tau <= cp->v_max))
        dv = 0.0;
    out->v = dv;
    out->tau = dtau;
    out->e = d_y - d_y_ref;
    out->x = dx;
    out->x_ref = dxr;
    out->rho = drho;
    out->h_stable = pmlm_h_stable_rate(cp, Hn, dHn, Cn, rho, drho);
    return PMLM_OK;
}

/* _h_stable_rate: d h_stable / d t with Cn/Hn constant in time. */
pmlm_real pmlm_h_stable_rate(const pmlm_controller_params *cp, pmlm_real Hn, pmlm_real dHn,
                             pmlm_real Cn, pmlm_real rho, pmlm_real drho)
{
    pmlm_real h = pmlm_h_stable(cp, Hn, Cn, rho), a, num, b, db;
    if (!(0.0 < h && h < PMLM_H_STABLE_MAX))
        return 0.0;
    a = Cn / Hn;
    num = cp->Kv + cp->gamma * rho * rho;
    b = num / Hn + cp->S;
    db = 2.0 * cp->gamma * rho * drho / Hn - num * dHn / (Hn * Hn);
    if (a > 0.0)
        return -2.0 * db / (b * b - a * a);
    return -2.0 * db / (b * b);
}
