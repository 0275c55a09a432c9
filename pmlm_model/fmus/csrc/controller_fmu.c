/* RobustBoundedController FMU: fmu_src/robust_bounded_controller.py over the C twins of
   core.ControllerParams, core.control and core.control_rates. */
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "model.h"
#include "nostates.h"

const int MODEL_TIME_DEPENDENT_OUTPUTS = 0;

void *model_parameters(Instance *comp, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    pmlm_controller_params *cp = malloc(sizeof *cp);
    if (!cp)
        return NULL;
    cp->constrained = v[VR_constrained].i != 0;
    cp->y_min = v[VR_y_min].r;
    cp->y_max = v[VR_y_max].r;
    cp->Kp = v[VR_Kp].r;
    cp->Kv = v[VR_Kv].r;
    cp->S = v[VR_S].r;
    cp->gamma = v[VR_gamma].r;
    cp->m_n = v[VR_m_n].r;
    cp->R_n = v[VR_R_n].r;
    cp->kf_n = v[VR_kf_n].r;
    cp->ke_n = v[VR_ke_n].r;
    cp->fv_n = v[VR_fv_n].r;
    cp->fs_n = v[VR_fs_n].r;
    cp->fc_n = v[VR_fc_n].r;
    cp->vs_n = v[VR_vs_n].r;
    cp->A1_n = v[VR_A1_n].r;
    cp->A2_n = v[VR_A2_n].r;
    cp->A3_n = v[VR_A3_n].r;
    cp->w_n = v[VR_w_n].r;
    cp->v_eps_n = v[VR_v_eps_n].r;
    cp->dM_max = v[VR_dM_max].r;
    cp->F_max = v[VR_F_max].r;
    cp->v_max = v[VR_v_max].r;
    if (pmlm_controller_params_check(cp, err) != PMLM_OK) {
        free(cp);
        return NULL;
    }
    return cp;
}

void model_free_parameters(void *po) { free(po); }

/* The interface's outputs (v, e, x, x_ref, rho, h_stable) from a ControlOutput. */
static void pick(const pmlm_control_output *o, double *out)
{
    out[0] = o->v;
    out[1] = o->e;
    out[2] = o->x;
    out[3] = o->x_ref;
    out[4] = o->rho;
    out[5] = o->h_stable;
}

pmlm_status model_outputs(Instance *comp, const void *po, double *out, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    pmlm_control_output o;
    PMLM_CHECK(pmlm_control(po, v[VR_y].r, v[VR_y_dot].r, v[VR_y_ref].r, v[VR_y_ref_dot].r,
                            v[VR_y_ref_ddot].r, &o, err));
    pick(&o, out);
    return PMLM_OK;
}

pmlm_status model_output_rates(Instance *comp, const void *po, const unsigned int *vr,
                               size_t n, double *rates, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    pmlm_control_output o;
    (void)vr;
    (void)n;
    PMLM_CHECK(pmlm_control_rates(
        po, v[VR_y].r, v[VR_y_dot].r, v[VR_y_ref].r, v[VR_y_ref_dot].r, v[VR_y_ref_ddot].r,
        pmlm_rate(comp, VR_y, v[VR_y_dot].r), pmlm_rate(comp, VR_y_dot, 0.0),
        pmlm_rate(comp, VR_y_ref, v[VR_y_ref_dot].r),
        pmlm_rate(comp, VR_y_ref_dot, v[VR_y_ref_ddot].r), pmlm_rate(comp, VR_y_ref_ddot, 0.0),
        NULL, &o, err));
    pick(&o, rates);
    return PMLM_OK;
}

/* The measured y outside (y_min, y_max): a trial step that left the bound. */
int model_shorter_step(const pmlm_error *err)
{
    return err->status == PMLM_BOUND_ERROR && strncmp(err->message, "y = ", 4) == 0;
}

pmlm_status model_initialize(Instance *comp, const void *po, pmlm_error *err)
{
    (void)po;
    (void)err;
    comp->flag = 0;
    return PMLM_OK;
}

void model_fresh_outputs(Instance *comp, double *vals, int *known)
{
    (void)comp;
    (void)vals;
    (void)known;
}

/* _step: warn once per crossing when h exceeds h_stable. */
pmlm_status model_step(Instance *comp, double t, double h, pmlm_error *err, int *retry)
{
    double h_stable;
    char a[32], b[32];
    (void)t;
    if (pmlm_step_output(comp, VR_h_stable - VR_v, &h_stable, err, retry) != PMLM_OK)
        return err->status;
    if (h > h_stable) {
        if (!comp->flag) {
            comp->flag = 1;
            pmlm_repr(h, a);
            pmlm_repr(h_stable, b);
            pmlm_warning(comp, "communication step %s s exceeds h_stable = %s s: the "
                         "zero-order-hold loop is unstable at this state (docs/design.md, "
                         "section 'Sampled-data stability near the bound'); reduce the step",
                         a, b);
        }
    } else
        comp->flag = 0;
    return PMLM_OK;
}

int model_next_event(Instance *comp, const void *po, double t, double *next)
{
    (void)comp;
    (void)po;
    (void)t;
    (void)next;
    return 0;
}
