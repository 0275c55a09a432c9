/* Twin of pmlm_model/core/transform.py: the tan state transformation, eq (8)-(12). */
#ifndef PMLM_TRANSFORM_H
#define PMLM_TRANSFORM_H

#include "plant.h"

pmlm_status pmlm_to_x(pmlm_real y, pmlm_real y_min, pmlm_real y_max, const char *name,
                      pmlm_real *x, pmlm_error *err);
pmlm_real pmlm_to_y(pmlm_real x, pmlm_real y_min, pmlm_real y_max);
pmlm_real pmlm_vel_to_x(pmlm_real x, pmlm_real y_dot, pmlm_real y_min, pmlm_real y_max);
pmlm_real pmlm_vel_to_y(pmlm_real x, pmlm_real x_dot, pmlm_real y_min, pmlm_real y_max);
pmlm_real pmlm_accel_to_x(pmlm_real x, pmlm_real x_dot, pmlm_real y_dot, pmlm_real y_ddot,
                          pmlm_real y_min, pmlm_real y_max);
pmlm_real pmlm_accel_to_y(pmlm_real x, pmlm_real x_dot, pmlm_real x_ddot, pmlm_real y_min,
                          pmlm_real y_max);

#endif
