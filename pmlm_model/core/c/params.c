/* Twin of pmlm_model/core/params.py: PlantParams.__post_init__ and
   ControllerParams.__post_init__ (the _check order: every field finite, then the
   positive ones, then the non-negative ones, then y_min < y_max). */
#include "params.h"

#include <stdio.h>

/* export */
typedef struct {
    const char *name;
    pmlm_real value;
} pmlm_field;

/* Twin of params._check on fields already known to be numbers. */
static pmlm_status pmlm_check_fields(const pmlm_field *f, int n, const char *const *positive,
                                     int n_pos, const char *const *nonnegative, int n_nonneg,
                                     pmlm_error *err)
{
    int i, j;
    for (i = 0; i < n; i++)
        if (!isfinite(f[i].value))
            return pmlm_parameter_error(err, f[i].name, f[i].value, "a finite number");
    for (j = 0; j < n_pos; j++)
        for (i = 0; i < n; i++)
            if (f[i].name == positive[j] && !(f[i].value > 0.0))
                return pmlm_parameter_error(err, f[i].name, f[i].value, "a value > 0");
    for (j = 0; j < n_nonneg; j++)
        for (i = 0; i < n; i++)
            if (f[i].name == nonnegative[j] && !(f[i].value >= 0.0))
                return pmlm_parameter_error(err, f[i].name, f[i].value, "a value >= 0");
    return PMLM_OK;
}
/* end export */

static const char M[] = "m", DM_AMP[] = "dm_amp", DM_FREQ[] = "dm_freq", R_[] = "R",
    KF[] = "kf", KE[] = "ke", FV[] = "fv", FS[] = "fs", FC[] = "fc", VS[] = "vs",
    A1[] = "A1", A2[] = "A2", A3[] = "A3", W[] = "w", V_EPS[] = "v_eps";

/* Twin of PlantParams.__post_init__. */
pmlm_status pmlm_plant_params_check(const pmlm_plant_params *p, pmlm_error *err)
{
    const pmlm_field f[] = {
        {M, p->m}, {DM_AMP, p->dm_amp}, {DM_FREQ, p->dm_freq}, {R_, p->R}, {KF, p->kf},
        {KE, p->ke}, {FV, p->fv}, {FS, p->fs}, {FC, p->fc}, {VS, p->vs}, {A1, p->A1},
        {A2, p->A2}, {A3, p->A3}, {W, p->w}, {V_EPS, p->v_eps}};
    static const char *const positive[] = {M, R_, KF, VS, V_EPS};
    static const char *const nonnegative[] = {KE, FV, FS, FC, DM_FREQ};
    return pmlm_check_fields(f, 15, positive, 5, nonnegative, 5, err);
}

/* export */
static const char Y_MIN[] = "y_min", Y_MAX[] = "y_max", KP[] = "Kp", KV[] = "Kv", S_[] = "S",
    GAMMA[] = "gamma", M_N[] = "m_n", R_N[] = "R_n", KF_N[] = "kf_n", KE_N[] = "ke_n",
    FV_N[] = "fv_n", FS_N[] = "fs_n", FC_N[] = "fc_n", VS_N[] = "vs_n", A1_N[] = "A1_n",
    A2_N[] = "A2_n", A3_N[] = "A3_n", W_N[] = "w_n", V_EPS_N[] = "v_eps_n",
    DM_MAX[] = "dM_max", F_MAX[] = "F_max", V_MAX[] = "v_max";

/* Twin of ControllerParams.__post_init__ (constrained is a bool: not checked). */
pmlm_status pmlm_controller_params_check(const pmlm_controller_params *cp, pmlm_error *err)
{
    const pmlm_field f[] = {
        {Y_MIN, cp->y_min}, {Y_MAX, cp->y_max}, {KP, cp->Kp}, {KV, cp->Kv}, {S_, cp->S},
        {GAMMA, cp->gamma}, {M_N, cp->m_n}, {R_N, cp->R_n}, {KF_N, cp->kf_n},
        {KE_N, cp->ke_n}, {FV_N, cp->fv_n}, {FS_N, cp->fs_n}, {FC_N, cp->fc_n},
        {VS_N, cp->vs_n}, {A1_N, cp->A1_n}, {A2_N, cp->A2_n}, {A3_N, cp->A3_n},
        {W_N, cp->w_n}, {V_EPS_N, cp->v_eps_n}, {DM_MAX, cp->dM_max}, {F_MAX, cp->F_max},
        {V_MAX, cp->v_max}};
    static const char *const positive[] = {M_N, R_N, KF_N, VS_N, V_EPS_N};
    static const char *const nonnegative[] = {KP, KV, S_, GAMMA, KE_N, FV_N, FS_N, FC_N,
                                              DM_MAX, F_MAX, V_MAX};
    char lo[32], expected[64];
    pmlm_status st = pmlm_check_fields(f, 22, positive, 5, nonnegative, 11, err);
    if (st != PMLM_OK)
        return st;
    if (!(cp->y_min < cp->y_max)) {
        pmlm_repr(cp->y_min, lo);
        snprintf(expected, sizeof expected, "y_max > y_min (y_min = %s)", lo);
        return pmlm_parameter_error(err, Y_MAX, cp->y_max, expected);
    }
    return PMLM_OK;
}

/* ControllerParams.L: the width of the admissible interval, y_max - y_min (Sec. III). */
pmlm_real pmlm_controller_params_L(const pmlm_controller_params *cp)
{
    return cp->y_max - cp->y_min;
}

/* ControllerParams.nominal: the nominal model as plant parameters (no mass variation). */
void pmlm_controller_params_nominal(const pmlm_controller_params *cp, pmlm_plant_params *nom)
{
    nom->m = cp->m_n;
    nom->dm_amp = 0.0;
    nom->dm_freq = 0.0;
    nom->R = cp->R_n;
    nom->kf = cp->kf_n;
    nom->ke = cp->ke_n;
    nom->fv = cp->fv_n;
    nom->fs = cp->fs_n;
    nom->fc = cp->fc_n;
    nom->vs = cp->vs_n;
    nom->A1 = cp->A1_n;
    nom->A2 = cp->A2_n;
    nom->A3 = cp->A3_n;
    nom->w = cp->w_n;
    nom->v_eps = cp->v_eps_n;
}
/* end export */
