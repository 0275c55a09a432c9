/* The Model Exchange hooks of a model without continuous states (N_STATES 0: Controller,
   Trajectory, Disturbance), as fmu_src/model.py's defaults. Included once, by that
   model's file. */
#ifndef PMLM_NOSTATES_H
#define PMLM_NOSTATES_H

#include "model.h"

void model_states(const Instance *comp, double *x)
{
    (void)comp;
    (void)x;
}

void model_set_states(Instance *comp, const double *x)
{
    (void)comp;
    (void)x;
}

pmlm_status model_derivatives(Instance *comp, const void *po, double *dx, pmlm_error *err)
{
    (void)comp;
    (void)po;
    (void)dx;
    (void)err;
    return PMLM_OK;
}

#endif
