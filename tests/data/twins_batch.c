/* Batch drivers of the C twins for tests/test_core_twins.py: each b_NAME evaluates one
   twin at n points. P holds np parameter rows of the function's layout (point i uses row
   i % np), X the n input rows, Y the n output rows; S gets each point's status and M (if
   not NULL) its message, PMLM_MESSAGE_SIZE bytes a point. Optional arguments given as NaN
   are None. */
#include <string.h>

#include "controller.h"
#include "disturbance.h"
#include "integrator.h"
#include "trajectory.h"

#define LOOP(NP, NX, NY)                                                                   \
    long i;                                                                                \
    for (i = 0; i < n; i++) {                                                              \
        const double *p = P + (i % np) * (NP);                                             \
        const double *x = X + i * (NX);                                                    \
        double *y = Y + i * (NY);                                                          \
        pmlm_error e;                                                                      \
        pmlm_status st = PMLM_OK;                                                          \
        e.message[0] = '\0';                                                               \
        (void)p;                                                                           \
        (void)x;                                                                           \
        (void)y;
#define END                                                                                \
    S[i] = (int)st;                                                                        \
    if (M != NULL)                                                                         \
        memcpy(M + i * PMLM_MESSAGE_SIZE, st ? e.message : "", st ? PMLM_MESSAGE_SIZE : 1); \
    }
#define ARGS long n, long np, const double *P, const double *X, double *Y, int *S, char *M
#define PLANT pmlm_plant_params pp; memcpy(&pp, p, sizeof pp);
#define CTRL pmlm_controller_params cp; cp.constrained = p[0] != 0.0;                     \
    memcpy(&cp.y_min, p + 1, 22 * sizeof(double));
#define OPT(v) ((v) == (v) ? &(v) : NULL)

void b_friction_force(ARGS) { LOOP(15, 1, 1) PLANT y[0] = pmlm_friction_force(&pp, x[0]); END }
void b_ripple_force(ARGS) { LOOP(15, 1, 1) PLANT y[0] = pmlm_ripple_force(&pp, x[0]); END }
void b_mass(ARGS) { LOOP(15, 1, 1) PLANT st = pmlm_mass(&pp, x[0], y, &e); END }
void b_check_mass(ARGS) { LOOP(15, 2, 1) PLANT st = pmlm_check_mass(&pp, x[0], x[1], &e); END }
void b_acceleration(ARGS)
{
    LOOP(15, 5, 1) PLANT st = pmlm_acceleration(&pp, x[0], x[1], x[2], x[3], x[4], y, &e); END
}
void b_acceleration_partials(ARGS)
{
    LOOP(15, 5, 4) PLANT
    st = pmlm_acceleration_partials(&pp, x[0], x[1], x[2], x[3], x[4], y, &e); END
}
void b_force_slopes(ARGS)
{
    LOOP(15, 2, 2) PLANT st = pmlm_force_slopes(&pp, x[0], x[1], y, y + 1, &e); END
}
void b_plant_rates(ARGS)
{
    LOOP(15, 7, 6) PLANT
    st = pmlm_plant_rates(&pp, x[0], x[1], x[2], x[3], x[4], x[5], x[6], y, &e); END
}
void b_ramp(ARGS)
{
    LOOP(15, 6, 4) PLANT pmlm_ramp_inputs r;
    y[3] = pmlm_ramp(x[0], x[1], x[2], x[3], x[4], &r);
    if (y[3] != 0.0) {
        pmlm_ramp_at(&r, x[5], y, y + 1);
        st = pmlm_ramp_accel_rate(&r, &pp, x[5], y + 2, &e);
    }
    END
}
void b_rk4_step(ARGS)
{
    LOOP(15, 8, 2) PLANT pmlm_ramp_inputs r;
    int has = pmlm_ramp(x[0], x[3], x[4], x[6], x[7], &r);
    st = pmlm_rk4_step(&pp, x[0], x[1], x[2], x[3], x[4], x[5], has ? &r : NULL, y, y + 1, &e);
    END
}
void b_stable_substep(ARGS) { LOOP(15, 1, 1) PLANT st = pmlm_stable_substep(&pp, x[0], y, &e); END }
void b_integrate(ARGS)
{
    LOOP(15, 9, 3) PLANT
    st = pmlm_integrate(&pp, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], y, &e); END
}
void b_rodas3_step(ARGS)
{
    LOOP(15, 6, 4) PLANT
    st = pmlm_rodas3_step(&pp, x[0], x[1], x[2], x[3], x[4], x[5], y, &e); END
}
void b_integrate_adaptive(ARGS)
{
    LOOP(15, 13, 7) PLANT pmlm_adaptive_result res;
    double h0 = x[10];
    st = pmlm_integrate_adaptive(&pp, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8],
                                 x[9], OPT(h0), x[11], x[12], &res, &e);
    if (st == PMLM_OK) {
        y[0] = res.y;
        y[1] = res.y_dot;
        y[2] = res.h_next;
        y[3] = (double)res.steps;
        y[4] = (double)res.rejected;
        y[5] = (double)res.f_evals;
        y[6] = (double)res.jac_evals;
    }
    END
}
void b_plant_step_values(ARGS)
{
    LOOP(15, 12, 3) PLANT int has_next;
    double h0 = x[9];
    st = pmlm_plant_step_values(&pp, x[0], x[1], x[2], x[3], x[4], x[5], x[6], (int)x[7],
                                x[8], OPT(h0), x[10], x[11], y, &has_next, &e);
    if (st == PMLM_OK && !has_next)
        y[2] = (double)NAN;
    END
}
void b_check_numerics(ARGS) { LOOP(1, 3, 1) st = pmlm_check_numerics(x[0], (int)x[1], x[2], &e); END }
void b_plant_params_check(ARGS) { LOOP(15, 1, 1) PLANT st = pmlm_plant_params_check(&pp, &e); END }
void b_controller_params_check(ARGS)
{
    LOOP(23, 1, 1) CTRL st = pmlm_controller_params_check(&cp, &e); END
}
void b_to_x(ARGS) { LOOP(1, 3, 1) st = pmlm_to_x(x[0], x[1], x[2], "y", y, &e); END }
void b_to_y(ARGS) { LOOP(1, 3, 1) y[0] = pmlm_to_y(x[0], x[1], x[2]); END }
void b_vel_to_x(ARGS) { LOOP(1, 4, 1) y[0] = pmlm_vel_to_x(x[0], x[1], x[2], x[3]); END }
void b_vel_to_y(ARGS) { LOOP(1, 4, 1) y[0] = pmlm_vel_to_y(x[0], x[1], x[2], x[3]); END }
void b_accel_to_x(ARGS)
{
    LOOP(1, 6, 1) y[0] = pmlm_accel_to_x(x[0], x[1], x[2], x[3], x[4], x[5]); END
}
void b_accel_to_y(ARGS) { LOOP(1, 5, 1) y[0] = pmlm_accel_to_y(x[0], x[1], x[2], x[3], x[4]); END }
void b_rho_bound(ARGS)
{
    LOOP(23, 5, 1) CTRL y[0] = pmlm_rho_bound(&cp, x[0], x[1], x[2], x[3], x[4]); END
}
void b_h_stable(ARGS) { LOOP(23, 3, 1) CTRL y[0] = pmlm_h_stable(&cp, x[0], x[1], x[2]); END }
void b_h_stable_rate(ARGS)
{
    LOOP(23, 5, 1) CTRL y[0] = pmlm_h_stable_rate(&cp, x[0], x[1], x[2], x[3], x[4]); END
}
void b_control(ARGS)
{
    LOOP(23, 5, 7) CTRL
    st = pmlm_control(&cp, x[0], x[1], x[2], x[3], x[4], (pmlm_control_output *)(void *)y, &e);
    END
}
void b_control_rates(ARGS)
{
    LOOP(23, 10, 7) CTRL
    st = pmlm_control_rates(&cp, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9],
                            NULL, (pmlm_control_output *)(void *)y, &e);
    END
}
#define TRAJ pmlm_trajectory tr; tr.kind = (int)p[0]; tr.amplitude = p[1]; tr.omega = p[2];  \
    tr.offset = p[3]; tr.t0 = p[4]; tr.rise_time = p[5];
void b_trajectory_evaluate(ARGS) { LOOP(6, 1, 3) TRAJ pmlm_trajectory_evaluate(&tr, x[0], y); END }
void b_trajectory_check(ARGS) { LOOP(6, 1, 1) TRAJ st = pmlm_trajectory_check(&tr, &e); END }
void b_trajectory_breakpoints(ARGS)
{
    LOOP(6, 1, 3) TRAJ y[2] = pmlm_trajectory_breakpoints(&tr, y); END
}
/* pulse train rows: n_starts, width, amplitude, alternate, shape, then 8 start times */
#define PULSES pmlm_pulse_train pt; pt.n_starts = (int)p[0]; pt.width = p[1];              \
    pt.amplitude = p[2]; pt.alternate = p[3] != 0.0; pt.shape = (int)p[4]; pt.start_times = p + 5;
void b_pulse_train_force(ARGS) { LOOP(13, 1, 1) PULSES y[0] = pmlm_pulse_train_force(&pt, x[0]); END }
void b_pulse_train_check(ARGS) { LOOP(13, 1, 1) PULSES st = pmlm_pulse_train_check(&pt, &e); END }
void b_pulse_train_breakpoints(ARGS)
{
    LOOP(13, 1, 17) PULSES y[16] = pmlm_pulse_train_breakpoints(&pt, y); END
}
/* pmlm_repr of each X row's one value, into M */
void b_repr(ARGS)
{
    LOOP(1, 1, 1) pmlm_repr(x[0], e.message); st = PMLM_PARAMETER_ERROR; END
}
