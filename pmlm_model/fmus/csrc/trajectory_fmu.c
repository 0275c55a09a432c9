/* Trajectory FMU: fmu_src/trajectory.py over the C twin of core.Trajectory. */
#include <stdlib.h>

#include "model.h"
#include "stateless.h"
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

int model_next_event(Instance *comp, const void *po, double t, double *next)
{
    pmlm_real points[2];
    (void)comp;
    return pmlm_next_breakpoint(points, pmlm_trajectory_breakpoints(po, points), t, next);
}
