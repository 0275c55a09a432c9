/* The model hooks of a model without states or steps of its own (Trajectory, Disturbance):
   outputs are functions of time and the parameters alone, as fmu_src/model.py's defaults
   (each model file adds its model_next_event).
   Included once, by that model's file. */
#ifndef PMLM_STATELESS_H
#define PMLM_STATELESS_H

#include "model.h"
#include "nostates.h"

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

#endif
