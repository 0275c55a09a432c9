/* The exported controller (pmlm_controller.h/.c, built with -DPMLM_REAL=float or double)
   behind a double interface, for loop.c: the paper's gains, bounds +-(0.1 + gap). */
#include "pmlm_controller.h"

int ctl(double gap, double y, double y_dot, double y_ref, double y_ref_dot,
        double y_ref_ddot, double *v, double *h_stable)
{
    pmlm_controller_params cp = {1, -0.101, 0.101, 100.0, 10.0, 1.0, 0.6954, 1.4, 5.6, 1.0,
                                 60.0, 5.0, 8.0, 5.0, 0.5, 3.0, 2.0, 1.0,
                                 209.43951023931953, 0.0001, 5.0, 1.0, 0.0};
    pmlm_control_output out;
    pmlm_error err;
    cp.y_min = (pmlm_real)-(0.1 + gap);
    cp.y_max = (pmlm_real)(0.1 + gap);
    if (pmlm_control(&cp, (pmlm_real)y, (pmlm_real)y_dot, (pmlm_real)y_ref,
                     (pmlm_real)y_ref_dot, (pmlm_real)y_ref_ddot, &out, &err) != PMLM_OK)
        return 1;
    *v = (double)out.v;
    *h_stable = (double)out.h_stable;
    return 0;
}
