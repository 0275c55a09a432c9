/* Twin of pmlm_model/core/trajectory.py: the references y_d(t), eq (44)-(45). */
#ifndef PMLM_TRAJECTORY_H
#define PMLM_TRAJECTORY_H

#include "plant.h"

/* TrajectoryKind */
enum { PMLM_STEP = 0, PMLM_SINE = 1, PMLM_SMOOTH_STEP = 2 };

/* Trajectory, field for field. */
typedef struct {
    int kind;
    pmlm_real amplitude, omega, offset, t0, rise_time;
} pmlm_trajectory;

pmlm_status pmlm_trajectory_check(const pmlm_trajectory *tr, pmlm_error *err);
void pmlm_trajectory_evaluate(const pmlm_trajectory *tr, pmlm_real t, pmlm_real out[3]);
int pmlm_trajectory_breakpoints(const pmlm_trajectory *tr, pmlm_real out[2]);

#endif
