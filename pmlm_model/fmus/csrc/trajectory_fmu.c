/* Trajectory FMU: fmu_src/trajectory.py over the C twin of core.Trajectory. */
#include <stdlib.h>

#include "model.h"
#include "trajectory.h"

void *model_parameters(Instance *comp, pmlm_error *err)
{
    pmlm_trajectory *tr = malloc(sizeof *tr);
    if (!tr)
        return NULL;
    tr->kind = comp->val[VR_kind].i;
    tr->amplitude = comp->val[VR_amplitude].r;
    tr->omega = comp->val[VR_omega].r;
    tr->offset = comp->val[VR_offset].r;
    tr->t0 = comp->val[VR_t0].r;
    tr->rise_time = comp->val[VR_rise_time].r;
    if (pmlm_trajectory_check(tr, err) != PMLM_OK) {
        free(tr);
        return NULL;
    }
    return tr;
}

void model_free_parameters(void *po) { free(po); }

pmlm_status model_outputs(Instance *comp, const void *po, double *out, pmlm_error *err)
{
    (void)err;
    pmlm_trajectory_evaluate(po, comp->t, out);
    return PMLM_OK;
}

pmlm_status model_initialize(Instance *comp, const void *po, pmlm_error *err)
{
    (void)comp;
    (void)po;
    (void)err;
    return PMLM_OK;
}

void model_fresh_outputs(Instance *comp, double *vals, int *known)
{
    (void)comp;
    (void)vals;
    (void)known;
}

int model_shorter_step(const pmlm_error *err)
{
    (void)err;
    return 0;
}

pmlm_status model_step(Instance *comp, double t, double h, pmlm_error *err, int *retry)
{
    (void)comp;
    (void)t;
    (void)h;
    (void)err;
    (void)retry;
    return PMLM_OK;
}

pmlm_status model_output_rates(Instance *comp, const void *po, const unsigned int *vr,
                               size_t n, double *rates, pmlm_error *err)
{
    (void)comp;
    (void)po;
    (void)vr;
    (void)n;
    (void)rates;
    return pmlm_fail(err, PMLM_PARAMETER_ERROR, "no output derivatives");
}

const int MODEL_TIME_DEPENDENT_OUTPUTS = 1;
