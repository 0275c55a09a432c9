/* Twin of pmlm_model/core/trajectory.py (Sec. V, eq 44-45). */
#include "trajectory.h"

#include <stdio.h>

/* Trajectory.__post_init__: kind, then every number finite, then a smooth step's rise. */
pmlm_status pmlm_trajectory_check(const pmlm_trajectory *tr, pmlm_error *err)
{
    static const char *const names[] = {"amplitude", "omega", "offset", "t0", "rise_time"};
    const pmlm_real values[] = {tr->amplitude, tr->omega, tr->offset, tr->t0, tr->rise_time};
    int i;
    if (tr->kind < PMLM_STEP || tr->kind > PMLM_SMOOTH_STEP)
        return pmlm_fail(err, PMLM_PARAMETER_ERROR, "parameter kind = %d is invalid: expected "
                         "0 (step), 1 (sine) or 2 (smooth step)", tr->kind);
    for (i = 0; i < 5; i++)
        if (!isfinite(values[i]))
            return pmlm_parameter_error(err, names[i], values[i], "a finite number");
    if (tr->kind == PMLM_SMOOTH_STEP && !(tr->rise_time > 0.0))
        return pmlm_parameter_error(err, "rise_time", tr->rise_time,
                                    "a value > 0 for a smooth step");
    return PMLM_OK;
}

/* Trajectory.evaluate: (y_ref, y_ref_dot, y_ref_ddot) at time t. */
void pmlm_trajectory_evaluate(const pmlm_trajectory *tr, pmlm_real t, pmlm_real out[3])
{
    pmlm_real tau = t - tr->t0, a, T, s, s2;
    if (tau < 0.0) {
        out[0] = tr->offset;
        out[1] = out[2] = 0.0;
        return;
    }
    a = tr->amplitude;
    if (tr->kind == PMLM_STEP) {
        out[0] = tr->offset + a;
        out[1] = out[2] = 0.0;
        return;
    }
    if (tr->kind == PMLM_SINE) {
        pmlm_real w = tr->omega, sn = sin(w * tau), c = cos(w * tau);
        out[0] = tr->offset + a * sn;
        out[1] = a * w * c;
        out[2] = -a * w * w * sn;
        return;
    }
    T = tr->rise_time;
    if (tau >= T) {
        out[0] = tr->offset + a;
        out[1] = out[2] = 0.0;
        return;
    }
    s = tau / T;
    s2 = s * s;
    out[0] = tr->offset + a * (s2 * s * (10.0 - 15.0 * s + 6.0 * s2));
    out[1] = a * (30.0 * s2 * (1.0 - s) * (1.0 - s) / T);
    out[2] = a * (60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (T * T));
}

/* Trajectory.breakpoints: the times where the reference or a derivative jumps; their count. */
int pmlm_trajectory_breakpoints(const pmlm_trajectory *tr, pmlm_real out[2])
{
    out[0] = tr->t0;
    if (tr->kind == PMLM_SMOOTH_STEP) {
        out[1] = tr->t0 + tr->rise_time;
        return 2;
    }
    return 1;
}
