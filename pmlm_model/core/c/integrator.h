/* Twin of pmlm_model/core/integrator.py: the RODAS3 plant integrator and plant_step. */
#ifndef PMLM_INTEGRATOR_H
#define PMLM_INTEGRATOR_H

#include "plant.h"

enum { PMLM_RK4 = 0, PMLM_RODAS3 = 1 };
#define PMLM_RTOL 1e-8
#define PMLM_ATOL 1e-10
#define PMLM_ATOL_V 1e-8

/* StepStats, and the state it reached. */
typedef struct {
    pmlm_real y, y_dot, h_next;
    long steps, rejected, f_evals, jac_evals;
} pmlm_adaptive_result;

int pmlm_stages(const pmlm_plant_params *p, pmlm_real t, pmlm_real y, pmlm_real yd,
                pmlm_real v, pmlm_real F_ext, pmlm_real h, const pmlm_real d[4],
                pmlm_real out[4], pmlm_error *err, pmlm_status *st);
pmlm_status pmlm_rodas3_step(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                             pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real h,
                             pmlm_real out[4], pmlm_error *err);
pmlm_status pmlm_check_all(pmlm_real h_max, pmlm_real rtol, pmlm_real atol, pmlm_real atol_v,
                           const pmlm_real *h0, pmlm_error *err);
pmlm_status pmlm_adaptive(const pmlm_plant_params *p, pmlm_real t, pmlm_real y, pmlm_real yd,
                          pmlm_real v, pmlm_real F_ext, pmlm_real dt, pmlm_real h_max,
                          pmlm_real rtol, pmlm_real atol, pmlm_real atol_v, const pmlm_real *h0,
                          pmlm_real v_dot, pmlm_real F_dot, pmlm_adaptive_result *res,
                          pmlm_error *err);
pmlm_status pmlm_integrate_adaptive(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                                    pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real dt,
                                    pmlm_real h_max, pmlm_real rtol, pmlm_real atol,
                                    pmlm_real atol_v, const pmlm_real *h0, pmlm_real v_dot,
                                    pmlm_real F_dot, pmlm_adaptive_result *res, pmlm_error *err);
pmlm_status pmlm_check_numerics(pmlm_real h_int, int integrator, pmlm_real tolerance,
                                pmlm_error *err);
pmlm_status pmlm_plant_step_values(const pmlm_plant_params *p, pmlm_real t, pmlm_real y,
                                   pmlm_real y_dot, pmlm_real v, pmlm_real F_ext, pmlm_real dt,
                                   pmlm_real h_int, int integrator, pmlm_real tolerance,
                                   const pmlm_real *h0, pmlm_real v_dot, pmlm_real F_dot,
                                   pmlm_real out[3], int *has_h_next, pmlm_error *err);

#endif
