/* Twin of pmlm_model/core/plant.py: the PMLM plant, eq (1)-(6), and its RK4 integrator. */
#ifndef PMLM_PLANT_H
#define PMLM_PLANT_H

#include "params.h"

/* export */
#define PMLM_PI 3.141592653589793 /* math.pi */
/* end export */

/* Ramp: the inputs varying linearly over a step from t0. */
typedef struct {
    pmlm_real t0, v, F_ext, v_dot, F_dot;
} pmlm_ramp_inputs;

void pmlm_ramp_at(const pmlm_ramp_inputs *r, pmlm_real t, pmlm_real *v, pmlm_real *F_ext);
pmlm_status pmlm_ramp_accel_rate(const pmlm_ramp_inputs *r, const pmlm_plant_params *p, pmlm_real t,
                                 pmlm_real *rate, pmlm_error *err);
int pmlm_ramp(pmlm_real t0, pmlm_real v, pmlm_real F_ext, pmlm_real v_dot, pmlm_real F_dot,
              pmlm_ramp_inputs *out);
pmlm_real pmlm_mass_at(const pmlm_plant_params *p, pmlm_real t);
pmlm_status pmlm_mass(const pmlm_plant_params *p, pmlm_real t, pmlm_real *m_t, pmlm_error *err);
pmlm_status pmlm_check_mass(const pmlm_plant_params *p, pmlm_real t0, pmlm_real t1,
                            pmlm_error *err);
pmlm_real pmlm_friction_force(const pmlm_plant_params *p, pmlm_real y_dot);
pmlm_real pmlm_ripple_force(const pmlm_plant_params *p, pmlm_real y);
pmlm_status pmlm_acceleration(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                              pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real *a,
                              pmlm_error *err);
pmlm_status pmlm_acceleration_partials(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                                       pmlm_real y_dot, pmlm_real v, pmlm_real F_ext,
                                       pmlm_real d[4], pmlm_error *err);
pmlm_status pmlm_force_slopes(const pmlm_plant_params *p, pmlm_real y, pmlm_real y_dot,
                              pmlm_real *f_fric, pmlm_real *f_ripple, pmlm_error *err);
pmlm_status pmlm_plant_rates(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                             pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real v_dot,
                             pmlm_real F_dot, pmlm_real out[6], pmlm_error *err);
pmlm_status pmlm_rk4_step(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                          pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real h,
                          const pmlm_ramp_inputs *inputs, pmlm_real *y_new, pmlm_real *yd_new,
                          pmlm_error *err);
pmlm_status pmlm_stable_substep(const pmlm_plant_params *p, pmlm_real t, pmlm_real *h,
                                pmlm_error *err);
pmlm_status pmlm_integrate(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                           pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real dt,
                           pmlm_real h_int, pmlm_real v_dot, pmlm_real F_dot, pmlm_real out[3],
                           pmlm_error *err);

#endif
