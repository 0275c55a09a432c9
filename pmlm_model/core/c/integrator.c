/* Twin of pmlm_model/core/integrator.py: RODAS3 (Sandu et al. 1997, Hairer & Wanner
   Sec. IV.7) on eq (1)-(6), the same operations in the same order. Optional arguments
   (Python None) are NULL pointers. */
#include "integrator.h"

#include <stdio.h>

#define SAFETY 0.9
#define FAC_MIN 0.2
#define FAC_MAX 5.0
#define MAX_STEPS 1000000L
#define KAPPA 0.02

/* _stages: one RODAS3 step from the partials d; 1 and out = (y1, yd1, err_y, err_yd),
   0 if the iteration matrix is not invertible (None), -1 if a stage failed (*st). */
int pmlm_stages(const pmlm_plant_params *p, pmlm_real t, pmlm_real y, pmlm_real yd,
                pmlm_real v, pmlm_real F_ext, pmlm_real h, const pmlm_real d[4],
                pmlm_real out[4], pmlm_error *err, pmlm_status *st)
{
    pmlm_real a0 = d[0], a_y = d[1], a_yd = d[2], a_t = d[3];
    pmlm_real r = 1.0 / h, g = 2.0 * r, w22 = g - a_yd, det = g * w22 - a_y, inv;
    pmlm_real b1, b2, u1y, u1v, u2y, u2v, y3, v3, f3, u3y, u3v, y4, v4, f4, u4y, u4v;
    if (!(det > 0.0))
        return 0;
    inv = 1.0 / det;
    b1 = yd;
    b2 = a0 + 0.5 * h * a_t;
    u1y = (w22 * b1 + b2) * inv;
    u1v = (g * b2 + a_y * b1) * inv;
    b1 = yd + 4.0 * r * u1y;
    b2 = a0 + 4.0 * r * u1v + 1.5 * h * a_t;
    u2y = (w22 * b1 + b2) * inv;
    u2v = (g * b2 + a_y * b1) * inv;
    y3 = y + 2.0 * u1y;
    v3 = yd + 2.0 * u1v;
    if ((*st = pmlm_acceleration(p, t + h, y3, v3, v, F_ext, &f3, err)) != PMLM_OK)
        return -1;
    b1 = v3 + r * (u1y - u2y);
    b2 = f3 + r * (u1v - u2v);
    u3y = (w22 * b1 + b2) * inv;
    u3v = (g * b2 + a_y * b1) * inv;
    y4 = y3 + u3y;
    v4 = v3 + u3v;
    if ((*st = pmlm_acceleration(p, t + h, y4, v4, v, F_ext, &f4, err)) != PMLM_OK)
        return -1;
    b1 = v4 + r * (u1y - u2y - 8.0 / 3.0 * u3y);
    b2 = f4 + r * (u1v - u2v - 8.0 / 3.0 * u3v);
    u4y = (w22 * b1 + b2) * inv;
    u4v = (g * b2 + a_y * b1) * inv;
    out[0] = y4 + u4y;
    out[1] = v4 + u4v;
    out[2] = u4y;
    out[3] = u4v;
    return 1;
}

/* rodas3_step: one RODAS3 step, IntegrationError if the iteration matrix is singular. */
pmlm_status pmlm_rodas3_step(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                             pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real h,
                             pmlm_real out[4], pmlm_error *err)
{
    pmlm_real d[4];
    pmlm_status st = PMLM_OK;
    char a[32], b[32];
    PMLM_CHECK(pmlm_acceleration_partials(p, t, y, y_dot, v, F_ext, d, err));
    switch (pmlm_stages(p, t, y, y_dot, v, F_ext, h, d, out, err, &st)) {
    case 1:
        return PMLM_OK;
    case -1:
        return st;
    default:
        pmlm_repr(t, a);
        pmlm_repr(h, b);
        return pmlm_fail(err, PMLM_INTEGRATION_ERROR,
                         "the RODAS3 iteration matrix is singular at t = %s s, h = %s s", a, b);
    }
}

/* _check: ParameterError unless value > 0 (positive) or >= 0, and not NaN. */
static pmlm_status pmlm_check(const char *name, pmlm_real value, int positive, pmlm_error *err)
{
    int ok = positive ? value > 0.0 : value >= 0.0;
    if (!(ok && !isnan(value)))
        return pmlm_parameter_error(err, name, value, positive ? "a value > 0" : "a value >= 0");
    return PMLM_OK;
}

/* _check_all: the arguments of integrate_adaptive, the first bad one named. */
pmlm_status pmlm_check_all(pmlm_real h_max, pmlm_real rtol, pmlm_real atol, pmlm_real atol_v,
                           const pmlm_real *h0, pmlm_error *err)
{
    if (!(h_max > 0.0 && rtol >= 0.0 && atol > 0.0 && atol_v > 0.0)) {
        PMLM_CHECK(pmlm_check("h_max", h_max, 1, err));
        PMLM_CHECK(pmlm_check("rtol", rtol, 0, err));
        PMLM_CHECK(pmlm_check("atol", atol, 1, err));
        PMLM_CHECK(pmlm_check("atol_v", atol_v, 1, err));
    }
    if (h0 != NULL && !(*h0 > 0.0))
        PMLM_CHECK(pmlm_check("h0", *h0, 1, err));
    return PMLM_OK;
}

/* _with_rates: the inputs' rates added to d a / d t. */
static pmlm_status pmlm_with_rates(const pmlm_plant_params *p, pmlm_real t, pmlm_real d[4],
                                   const pmlm_ramp_inputs *inputs, pmlm_error *err)
{
    pmlm_real rate;
    PMLM_CHECK(pmlm_ramp_accel_rate(inputs, p, t, &rate, err));
    d[3] = d[3] + rate;
    return PMLM_OK;
}

/* _adaptive: the error-controlled sub-steps of integrate_adaptive (dt > 0, checked). */
pmlm_status pmlm_adaptive(const pmlm_plant_params *p, pmlm_real t, pmlm_real y, pmlm_real yd,
                          pmlm_real v, pmlm_real F_ext, pmlm_real dt, pmlm_real h_max,
                          pmlm_real rtol, pmlm_real atol, pmlm_real atol_v, const pmlm_real *h0,
                          pmlm_real v_dot, pmlm_real F_dot, pmlm_adaptive_result *res,
                          pmlm_error *err)
{
    pmlm_real t_end = t + dt, state_t = t, first = h0 == NULL ? dt : *h0;
    pmlm_real h = first < h_max ? first : h_max; /* min(h_max, ...) */
    pmlm_real h_next = 0.0, near = 20.0 * p->v_eps, vh = v, fh = F_ext;
    pmlm_real d[4], d1[4], out[4], remaining, hh, kappa, err2, y1 = 0.0, yd1 = 0.0;
    long steps = 0, rejected = 0, singular = 0, jac = 0;
    int rejected_here = 0, last, have_d1, k, i;
    pmlm_ramp_inputs inputs;
    int has_inputs = pmlm_ramp(t, v, F_ext, v_dot, F_dot, &inputs);
    pmlm_status st = PMLM_OK;
    char s[7][32];
    PMLM_CHECK(pmlm_acceleration_partials(p, t, y, yd, v, F_ext, d, err));
    if (has_inputs)
        PMLM_CHECK(pmlm_with_rates(p, t, d, &inputs, err));
    jac += 1;
    for (;;) {
        remaining = t_end - t;
        last = h >= remaining * (1.0 - 1e-6) || (1.01 * h >= remaining && remaining <= h_max) ||
               t + h >= t_end;
        hh = last ? remaining : h;
        if (!(hh > 0.0)) /* t + dt rounds to t (dt below t's resolution): one sub-step of dt */
            hh = dt;
        if (has_inputs)
            pmlm_ramp_at(&inputs, t + hh, &vh, &fh);
        k = pmlm_stages(p, t, y, yd, vh, fh, hh, d, out, err, &st);
        if (k < 0)
            return st;
        have_d1 = 0;
        kappa = 0.0;
        if (k == 0) {
            singular += 1;
            err2 = HUGE_VAL;
        } else {
            pmlm_real e_y, e_v, ay, ay1, av, av1, q_y, q_v;
            y1 = out[0];
            yd1 = out[1];
            e_y = out[2];
            e_v = out[3];
            ay = fabs(y);
            ay1 = fabs(y1);
            av = fabs(yd);
            av1 = fabs(yd1);
            q_y = e_y / (atol + rtol * (ay > ay1 ? ay : ay1));
            q_v = e_v / (atol_v + rtol * (av > av1 ? av : av1));
            err2 = 0.5 * (q_y * q_y + q_v * q_v);
            if (err2 <= 1.0
                && (yd * yd1 <= 0.0 || (-near < yd && yd < near) || (-near < yd1 && yd1 < near))) {
                PMLM_CHECK(pmlm_acceleration_partials(p, t + hh, y1, yd1, vh, fh, d1, err));
                if (has_inputs)
                    PMLM_CHECK(pmlm_with_rates(p, t + hh, d1, &inputs, err));
                have_d1 = 1;
                jac += 1;
                kappa = 0.5 * hh * fabs(d1[2] - d[2]);
                if (kappa > KAPPA) {
                    err2 = pow(kappa / KAPPA, 3);
                    have_d1 = 0;
                }
            }
        }
        if (err2 <= 1.0) {
            pmlm_real fac, fac_max, h_new;
            steps += 1;
            fac = err2 > 0.0 ? SAFETY * pow(err2, -1.0 / 6.0) : FAC_MAX;
            fac_max = rejected_here ? 1.0 : FAC_MAX;
            fac = fac < FAC_MIN ? FAC_MIN : (fac > fac_max ? fac_max : fac);
            h_new = hh * fac;
            if (kappa > 0.0) {
                pmlm_real cap = hh * SAFETY * sqrt(KAPPA / kappa);
                h_new = cap < h_new ? cap : h_new; /* min(h_new, cap) */
            }
            if (last && fac >= 1.0)
                h_new = h > h_new ? h : h_new; /* max(h_new, h) */
            if (h_new > h_max)
                h_new = h_max;
            if (steps == 1)
                h_next = h_new;
            if (last) {
                res->y = y1;
                res->y_dot = yd1;
                res->h_next = h_next;
                res->steps = steps;
                res->rejected = rejected;
                res->f_evals = jac + 2 * (steps + rejected - singular);
                res->jac_evals = jac;
                return PMLM_OK;
            }
            t += hh;
            y = y1;
            yd = yd1;
            h = h_new;
            rejected_here = 0;
            if (!have_d1) {
                PMLM_CHECK(pmlm_acceleration_partials(p, t, y, yd, vh, fh, d, err));
                if (has_inputs)
                    PMLM_CHECK(pmlm_with_rates(p, t, d, &inputs, err));
                jac += 1;
            } else {
                for (i = 0; i < 4; i++)
                    d[i] = d1[i];
            }
        } else {
            pmlm_real h_min, at_end = fabs(t_end);
            rejected += 1;
            rejected_here = 1;
            if (err2 < HUGE_VAL) {
                pmlm_real fac = SAFETY * pow(err2, -1.0 / 6.0);
                h = hh * (fac > FAC_MIN ? fac : FAC_MIN); /* max(_FAC_MIN, ...) */
            } else {
                h = 0.25 * hh;
            }
            h_min = 1e-14 * (at_end > 1.0 ? at_end : 1.0); /* max(1.0, abs(t_end)) */
            if (h < h_min) {
                pmlm_repr(h_min, s[0]);
                pmlm_repr(t, s[1]);
                pmlm_repr(y, s[2]);
                pmlm_repr(yd, s[3]);
                pmlm_repr(vh, s[4]);
                pmlm_repr(fh, s[5]);
                return pmlm_fail(err, PMLM_INTEGRATION_ERROR,
                                 "the plant sub-step fell below %s s at t = %s s (y = %s m, "
                                 "y_dot = %s m/s, v = %s V, F_ext = %s N): the state or the "
                                 "inputs are not finite, or the tolerances are too tight",
                                 s[0], s[1], s[2], s[3], s[4], s[5]);
            }
        }
        if (steps + rejected > MAX_STEPS) {
            pmlm_repr(state_t, s[0]);
            pmlm_repr(t_end, s[1]);
            return pmlm_fail(err, PMLM_INTEGRATION_ERROR,
                             "more than %ld plant sub-steps in [%s, %s] s; loosen "
                             "rtol/atol/atol_v or shorten the communication step",
                             MAX_STEPS, s[0], s[1]);
        }
    }
}

/* integrate_adaptive: advance by dt with error-controlled RODAS3 sub-steps. */
pmlm_status pmlm_integrate_adaptive(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                                    pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real dt,
                                    pmlm_real h_max, pmlm_real rtol, pmlm_real atol,
                                    pmlm_real atol_v, const pmlm_real *h0, pmlm_real v_dot,
                                    pmlm_real F_dot, pmlm_adaptive_result *res, pmlm_error *err)
{
    PMLM_CHECK(pmlm_check_all(h_max, rtol, atol, atol_v, h0, err));
    if (!(dt > 0.0)) {
        res->y = y;
        res->y_dot = y_dot;
        res->h_next = h0 == NULL ? h_max : *h0;
        res->steps = res->rejected = res->f_evals = res->jac_evals = 0;
        return PMLM_OK;
    }
    return pmlm_adaptive(p, t, y, y_dot, v, F_ext, dt, h_max, rtol, atol, atol_v, h0, v_dot,
                         F_dot, res, err);
}

/* check_numerics: h_int finite > 0, integrator RK4 or RODAS3, tolerance in (0, 1). */
pmlm_status pmlm_check_numerics(pmlm_real h_int, int integrator, pmlm_real tolerance,
                                pmlm_error *err)
{
    if (!(isfinite(h_int) && h_int > 0.0))
        return pmlm_parameter_error(err, "h_int", h_int, "a finite value > 0");
    if (integrator != PMLM_RK4 && integrator != PMLM_RODAS3)
        return pmlm_fail(err, PMLM_PARAMETER_ERROR, "parameter integrator = %d is invalid: "
                         "expected 0 (RK4) or 1 (RODAS3)", integrator);
    if (!(isfinite(tolerance) && 0.0 < tolerance && tolerance < 1.0))
        return pmlm_parameter_error(err, "tolerance", tolerance, "a value in (0, 1)");
    return PMLM_OK;
}

/* plant_step_values: one communication step; out = (y, y_dot, h_next), *has_h_next 0 for
   RK4 (None). */
pmlm_status pmlm_plant_step_values(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                                   pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real dt,
                                   pmlm_real h_int, int integrator, pmlm_real tolerance,
                                   const pmlm_real *h0, pmlm_real v_dot, pmlm_real F_dot,
                                   pmlm_real out[3], int *has_h_next, pmlm_error *err)
{
    PMLM_CHECK(pmlm_check_mass(p, t, t + dt, err));
    if (integrator == PMLM_RODAS3) {
        pmlm_adaptive_result res;
        pmlm_real atol = 0.01 * tolerance;
        PMLM_CHECK(pmlm_check_all(h_int, tolerance, atol, tolerance, h0, err));
        *has_h_next = 1;
        if (!(dt > 0.0)) {
            out[0] = y;
            out[1] = y_dot;
            out[2] = h0 == NULL ? h_int : *h0;
            return PMLM_OK;
        }
        PMLM_CHECK(pmlm_adaptive(p, t, y, y_dot, v, F_ext, dt, h_int, tolerance, atol, tolerance,
                                 h0, v_dot, F_dot, &res, err));
        out[0] = res.y;
        out[1] = res.y_dot;
        out[2] = res.h_next;
        return PMLM_OK;
    }
    if (integrator == PMLM_RK4) {
        pmlm_real s[3];
        PMLM_CHECK(pmlm_integrate(p, t, y, y_dot, v, F_ext, dt, h_int, v_dot, F_dot, s, err));
        out[0] = s[1];
        out[1] = s[2];
        out[2] = 0.0;
        *has_h_next = 0;
        return PMLM_OK;
    }
    return pmlm_fail(err, PMLM_PARAMETER_ERROR, "parameter integrator = %d is invalid: "
                     "expected 0 (RK4) or 1 (RODAS3)", integrator);
}
