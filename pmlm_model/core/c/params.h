/* Twin of pmlm_model/core/params.py: the parameter sets and their checks. */
#ifndef PMLM_PARAMS_H
#define PMLM_PARAMS_H

#include "errors.h"

/* export */
/* PlantParams, eq (1)-(6), field for field (Table 1 are the Python defaults). */
typedef struct {
    pmlm_real m, dm_amp, dm_freq, R, kf, ke, fv, fs, fc, vs, A1, A2, A3, w, v_eps;
} pmlm_plant_params;

/* ControllerParams, eq (25), field for field; constrained is 0 or 1. */
typedef struct {
    int constrained;
    pmlm_real y_min, y_max, Kp, Kv, S, gamma;
    pmlm_real m_n, R_n, kf_n, ke_n, fv_n, fs_n, fc_n, vs_n, A1_n, A2_n, A3_n, w_n, v_eps_n;
    pmlm_real dM_max, F_max, v_max;
} pmlm_controller_params;

/* ControllerParams.__post_init__: ParameterError naming the first bad field. */
pmlm_status pmlm_controller_params_check(const pmlm_controller_params *cp, pmlm_error *err);
/* end export */

pmlm_status pmlm_plant_params_check(const pmlm_plant_params *p, pmlm_error *err);
pmlm_real pmlm_controller_params_L(const pmlm_controller_params *cp);
void pmlm_controller_params_nominal(const pmlm_controller_params *cp, pmlm_plant_params *nom);

#endif
