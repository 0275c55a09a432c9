/* Twin of pmlm_model/core/transform.py, eq (8)-(12): the same operations in the same order. */
#include "transform.h"

/* export */
/* to_x, eq (8)/(9): BoundError naming `name` if y is not inside (y_min, y_max). */
pmlm_status pmlm_to_x(pmlm_real y, pmlm_real y_min, pmlm_real y_max, const char *name,
                      pmlm_real *x, pmlm_error *err)
{
    pmlm_real L, mid;
    if (!(y_min < y && y < y_max))
        return pmlm_bound_error(err, name, y, y_min, y_max);
    L = y_max - y_min;
    mid = 0.5 * (y_min + y_max);
    if (y <= mid - 0.25 * L)
        *x = -1.0 / tan(PMLM_PI * (y - y_min) / L);
    else if (y >= mid + 0.25 * L)
        *x = 1.0 / tan(PMLM_PI * (y_max - y) / L);
    else
        *x = tan(PMLM_PI * (y - mid) / L);
    return PMLM_OK;
}
/* end export */

/* to_y, eq (10). */
pmlm_real pmlm_to_y(pmlm_real x, pmlm_real y_min, pmlm_real y_max)
{
    pmlm_real L = y_max - y_min;
    if (x > 1.0)
        return y_max - L / PMLM_PI * atan(1.0 / x);
    if (x < -1.0)
        return y_min - L / PMLM_PI * atan(1.0 / x);
    return 0.5 * (y_min + y_max) + L / PMLM_PI * atan(x);
}

/* export */
/* vel_to_x, the inverse of eq (11). */
pmlm_real pmlm_vel_to_x(pmlm_real x, pmlm_real y_dot, pmlm_real y_min, pmlm_real y_max)
{
    return PMLM_PI / (y_max - y_min) * (1.0 + x * x) * y_dot;
}
/* end export */

/* vel_to_y, eq (11). */
pmlm_real pmlm_vel_to_y(pmlm_real x, pmlm_real x_dot, pmlm_real y_min, pmlm_real y_max)
{
    return (y_max - y_min) / PMLM_PI * x_dot / (1.0 + x * x);
}

/* export */
/* accel_to_x, from eq (12). */
pmlm_real pmlm_accel_to_x(pmlm_real x, pmlm_real x_dot, pmlm_real y_dot, pmlm_real y_ddot,
                          pmlm_real y_min, pmlm_real y_max)
{
    return PMLM_PI / (y_max - y_min) * ((1.0 + x * x) * y_ddot + 2.0 * x * x_dot * y_dot);
}
/* end export */

/* accel_to_y, eq (12). */
pmlm_real pmlm_accel_to_y(pmlm_real x, pmlm_real x_dot, pmlm_real x_ddot, pmlm_real y_min,
                          pmlm_real y_max)
{
    pmlm_real q = 1.0 + x * x;
    return (y_max - y_min) / PMLM_PI * (q * x_ddot - 2.0 * x * x_dot * x_dot) / (q * q);
}
