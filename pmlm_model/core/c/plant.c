/* Twin of pmlm_model/core/plant.py: each function has the name of its Python twin, the
   same operations in the same order (build with -ffp-contract=off, no -ffast-math).
   Python raising an exception is a non-zero pmlm_status here, with the same message. */
#include "plant.h"

/* Ramp.at: (v, F_ext) at time t. */
void pmlm_ramp_at(const pmlm_ramp_inputs *r, pmlm_real t, pmlm_real *v, pmlm_real *F_ext)
{
    pmlm_real s = t - r->t0;
    *v = r->v + r->v_dot * s;
    *F_ext = r->F_ext + r->F_dot * s;
}

/* Ramp.accel_rate, eq (1)/(6): (kf v_dot / R + F_dot) / m(t). */
pmlm_status pmlm_ramp_accel_rate(const pmlm_ramp_inputs *r, const pmlm_plant_params *p, pmlm_real t,
                                 pmlm_real *rate, pmlm_error *err)
{
    pmlm_real m_t;
    PMLM_CHECK(pmlm_mass(p, t, &m_t, err));
    *rate = (p->kf * r->v_dot / p->R + r->F_dot) / m_t;
    return PMLM_OK;
}

/* ramp: 1 and the Ramp in *out, or 0 (None) if both rates are 0. */
int pmlm_ramp(pmlm_real t0, pmlm_real v, pmlm_real F_ext, pmlm_real v_dot, pmlm_real F_dot,
              pmlm_ramp_inputs *out)
{
    if (v_dot == 0.0 && F_dot == 0.0)
        return 0;
    out->t0 = t0;
    out->v = v;
    out->F_ext = F_ext;
    out->v_dot = v_dot;
    out->F_dot = F_dot;
    return 1;
}

/* _mass_at: m(t) = m + dm_amp*sin(dm_freq*t) (Sec. V-A), unchecked. */
pmlm_real pmlm_mass_at(const pmlm_plant_params *p, pmlm_real t)
{
    return p->m + p->dm_amp * sin(p->dm_freq * t);
}

/* mass: m(t), MassError if not > 0. */
pmlm_status pmlm_mass(const pmlm_plant_params *p, pmlm_real t, pmlm_real *m_t, pmlm_error *err)
{
    *m_t = pmlm_mass_at(p, t);
    if (!(*m_t > 0.0))
        return pmlm_mass_error(err, t, *m_t);
    return PMLM_OK;
}

/* check_mass: MassError at the lowest m(t) on [t0, t1] if it is not > 0 (Sec. V-A). */
pmlm_status pmlm_check_mass(const pmlm_plant_params *p, pmlm_real t0, pmlm_real t1,
                            pmlm_error *err)
{
    const pmlm_real half_pi = 0.5 * PMLM_PI, two_pi = 2.0 * PMLM_PI;
    pmlm_real a = p->dm_amp, w = p->dm_freq;
    pmlm_real t_low = t0, m_low = pmlm_mass_at(p, t0);
    pmlm_real m_t = pmlm_mass_at(p, t1);
    if (m_t < m_low) {
        t_low = t1;
        m_low = m_t;
    }
    if (a != 0.0 && w > 0.0) {
        pmlm_real trough = a > 0.0 ? -half_pi : half_pi;
        pmlm_real k = ceil((w * t0 - trough) / two_pi);
        pmlm_real t_tr = (trough + two_pi * k) / w;
        if (t_tr <= t1) {
            m_t = pmlm_mass_at(p, t_tr);
            if (m_t < m_low) {
                t_low = t_tr;
                m_low = m_t;
            }
        }
    }
    if (!(m_low > 0.0))
        return pmlm_mass_error(err, t_low, m_low);
    return PMLM_OK;
}

/* export */
/* friction_force: Stribeck friction, eq (3) corrected, sgn regularised as tanh. */
pmlm_real pmlm_friction_force(const pmlm_plant_params *p, pmlm_real y_dot)
{
    pmlm_real r = y_dot / p->vs;
    pmlm_real coulomb = p->fc + (p->fs - p->fc) * exp(-r * r);
    return coulomb * tanh(y_dot / p->v_eps) + p->fv * y_dot;
}

/* ripple_force: force ripple, eq (4). */
pmlm_real pmlm_ripple_force(const pmlm_plant_params *p, pmlm_real y)
{
    pmlm_real wy = p->w * y;
    return p->A1 * sin(wy) + p->A2 * sin(3.0 * wy) + p->A3 * sin(5.0 * wy);
}
/* end export */

/* acceleration, eq (1)/(6). */
pmlm_status pmlm_acceleration(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                              pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real *a,
                              pmlm_error *err)
{
    pmlm_real d = pmlm_friction_force(p, y_dot) + pmlm_ripple_force(p, y) - F_ext;
    pmlm_real kf = p->kf, R = p->R, m_t;
    pmlm_real num = kf * v - kf * p->ke * y_dot - R * d;
    PMLM_CHECK(pmlm_mass(p, t, &m_t, err));
    *a = num / (R * m_t);
    return PMLM_OK;
}

/* acceleration_partials, eq (1)/(6): d = (a, a_y, a_yd, a_t). */
pmlm_status pmlm_acceleration_partials(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                                       pmlm_real y_dot, pmlm_real v, pmlm_real F_ext,
                                       pmlm_real d[4], pmlm_error *err)
{
    pmlm_real m_t, wy, ripple, d_ripple, r, stribeck, coulomb, sgn, fric, d_fric, rm, a, m_dot;
    PMLM_CHECK(pmlm_mass(p, t, &m_t, err));
    wy = p->w * y;
    ripple = p->A1 * sin(wy) + p->A2 * sin(3.0 * wy) + p->A3 * sin(5.0 * wy);
    d_ripple = p->w * (p->A1 * cos(wy) + 3.0 * p->A2 * cos(3.0 * wy)
                       + 5.0 * p->A3 * cos(5.0 * wy));
    r = y_dot / p->vs;
    stribeck = (p->fs - p->fc) * exp(-r * r);
    coulomb = p->fc + stribeck;
    sgn = tanh(y_dot / p->v_eps);
    fric = coulomb * sgn + p->fv * y_dot;
    d_fric = -2.0 * r / p->vs * stribeck * sgn + coulomb * (1.0 - sgn * sgn) / p->v_eps + p->fv;
    rm = p->R * m_t;
    a = (p->kf * v - p->kf * p->ke * y_dot - p->R * (fric + ripple - F_ext)) / rm;
    m_dot = p->dm_amp * p->dm_freq * cos(p->dm_freq * t);
    d[0] = a;
    d[1] = -d_ripple / m_t;
    d[2] = -(p->kf * p->ke + p->R * d_fric) / rm;
    d[3] = -a * m_dot / m_t;
    return PMLM_OK;
}

/* force_slopes: (d F_fric / d y_dot, d F_ripple / d y) of eq (3)-(4). */
pmlm_status pmlm_force_slopes(const pmlm_plant_params *p, pmlm_real y, pmlm_real y_dot,
                              pmlm_real *f_fric, pmlm_real *f_ripple, pmlm_error *err)
{
    pmlm_real d[4], m0;
    PMLM_CHECK(pmlm_acceleration_partials(p, 0.0, y, y_dot, 0.0, 0.0, d, err));
    PMLM_CHECK(pmlm_mass(p, 0.0, &m0, err));
    *f_fric = -(d[2] * p->R * m0 + p->kf * p->ke) / p->R;
    *f_ripple = -d[1] * m0;
    return PMLM_OK;
}

/* plant_rates: (y', y_dot', y_ddot', F_fric', F_ripple', m'). */
pmlm_status pmlm_plant_rates(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                             pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real v_dot,
                             pmlm_real F_dot, pmlm_real out[6], pmlm_error *err)
{
    pmlm_real d[4], f_fric, f_ripple, m_dot, rate;
    pmlm_ramp_inputs r;
    PMLM_CHECK(pmlm_acceleration_partials(p, t, y, y_dot, v, F_ext, d, err));
    if (v_dot != 0.0 || F_dot != 0.0) {
        r.t0 = t;
        r.v = v;
        r.F_ext = F_ext;
        r.v_dot = v_dot;
        r.F_dot = F_dot;
        PMLM_CHECK(pmlm_ramp_accel_rate(&r, p, t, &rate, err));
        d[3] += rate;
    }
    PMLM_CHECK(pmlm_force_slopes(p, y, y_dot, &f_fric, &f_ripple, err));
    m_dot = p->dm_amp * p->dm_freq * cos(p->dm_freq * t);
    out[0] = y_dot;
    out[1] = d[0];
    out[2] = d[1] * y_dot + d[2] * d[0] + d[3];
    out[3] = f_fric * d[0];
    out[4] = f_ripple * y_dot;
    out[5] = m_dot;
    return PMLM_OK;
}

/* rk4_step: one classical RK4 step, inputs held (inputs NULL) or ramped. */
pmlm_status pmlm_rk4_step(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                          pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real h,
                          const pmlm_ramp_inputs *inputs, pmlm_real *y_new, pmlm_real *yd_new,
                          pmlm_error *err)
{
    pmlm_real v0, vm, v1, f0, fm, f1, a1, a2, a3, a4, y2, yd2, y3, yd3, y4, yd4;
    if (inputs == NULL) {
        v0 = vm = v1 = v;
        f0 = fm = f1 = F_ext;
    } else {
        pmlm_ramp_at(inputs, t, &v0, &f0);
        pmlm_ramp_at(inputs, t + 0.5 * h, &vm, &fm);
        pmlm_ramp_at(inputs, t + h, &v1, &f1);
    }
    PMLM_CHECK(pmlm_acceleration(p, t, y, y_dot, v0, f0, &a1, err));
    y2 = y + 0.5 * h * y_dot;
    yd2 = y_dot + 0.5 * h * a1;
    PMLM_CHECK(pmlm_acceleration(p, t + 0.5 * h, y2, yd2, vm, fm, &a2, err));
    y3 = y + 0.5 * h * yd2;
    yd3 = y_dot + 0.5 * h * a2;
    PMLM_CHECK(pmlm_acceleration(p, t + 0.5 * h, y3, yd3, vm, fm, &a3, err));
    y4 = y + h * yd3;
    yd4 = y_dot + h * a3;
    PMLM_CHECK(pmlm_acceleration(p, t + h, y4, yd4, v1, f1, &a4, err));
    *y_new = y + h / 6.0 * (y_dot + 2.0 * yd2 + 2.0 * yd3 + yd4);
    *yd_new = y_dot + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
    return PMLM_OK;
}

/* stable_substep: 2.5 / lambda, the largest RK4 step stable at rest. */
pmlm_status pmlm_stable_substep(const pmlm_plant_params *p, pmlm_real t, pmlm_real *h,
                                pmlm_error *err)
{
    pmlm_real m_t, lam;
    pmlm_real num = p->fs / p->v_eps + p->fv + p->kf * p->ke / p->R;
    PMLM_CHECK(pmlm_mass(p, t, &m_t, err));
    lam = num / m_t;
    *h = 2.5 / lam;
    return PMLM_OK;
}

/* integrate: advance by dt in n = ceil(dt / h) equal RK4 sub-steps; out = (t, y, y_dot). */
pmlm_status pmlm_integrate(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                           pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real dt,
                           pmlm_real h_int, pmlm_real v_dot, pmlm_real F_dot, pmlm_real out[3],
                           pmlm_error *err)
{
    pmlm_ramp_inputs r;
    int has_ramp = pmlm_ramp(t, v, F_ext, v_dot, F_dot, &r);
    pmlm_real h_max, h, n, i, yy = y, yd = y_dot;
    out[0] = t;
    out[1] = y;
    out[2] = y_dot;
    if (!(dt > 0.0))
        return PMLM_OK;
    PMLM_CHECK(pmlm_stable_substep(p, t, &h_max, err));
    h_max = h_max < h_int ? h_max : h_int; /* min(h_int, stable_substep) */
    n = ceil(dt / h_max - 1e-9);
    n = n > 1.0 ? n : 1.0;
    h = dt / n;
    for (i = 0.0; i < n; i += 1.0)
        PMLM_CHECK(pmlm_rk4_step(p, t + i * h, yy, yd, v, F_ext, h, has_ramp ? &r : NULL,
                                 &yy, &yd, err));
    out[0] = t + dt;
    out[1] = yy;
    out[2] = yd;
    return PMLM_OK;
}
