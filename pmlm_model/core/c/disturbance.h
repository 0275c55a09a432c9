/* Twin of pmlm_model/core/disturbance.py: the pulse train F_ext(t). */
#ifndef PMLM_DISTURBANCE_H
#define PMLM_DISTURBANCE_H

#include "plant.h"

enum { PMLM_RECTANGULAR = 0, PMLM_RAISED_COSINE = 1 };

/* PulseTrain, field for field; start_times sorted, n_starts of them. */
typedef struct {
    const pmlm_real *start_times;
    int n_starts;
    pmlm_real width, amplitude;
    int alternate, shape;
} pmlm_pulse_train;

pmlm_status pmlm_pulse_train_check(const pmlm_pulse_train *pt, pmlm_error *err);
pmlm_real pmlm_pulse_train_force(const pmlm_pulse_train *pt, pmlm_real t);
int pmlm_pulse_train_breakpoints(const pmlm_pulse_train *pt, pmlm_real *out);

#endif
