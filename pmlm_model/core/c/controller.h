/* Twin of pmlm_model/core/controller.py: the robust bounded controller, eq (25). */
#ifndef PMLM_CONTROLLER_H
#define PMLM_CONTROLLER_H

#include "transform.h"

/* export */
#define PMLM_H_STABLE_MAX 1.0 /* H_STABLE_MAX (s) */

/* ControlOutput: what the controller computes at one instant. */
typedef struct {
    pmlm_real v;        /* applied voltage (V), after the optional limit v_max */
    pmlm_real tau;      /* the unlimited control law eq (25) (V) */
    pmlm_real e;        /* tracking error y - y_ref (m) */
    pmlm_real x;        /* transformed position (eq 8; = y for the baseline) */
    pmlm_real x_ref;    /* transformed reference (eq 9; = y_ref for the baseline) */
    pmlm_real rho;      /* uncertainty bound, eq (22) */
    pmlm_real h_stable; /* largest stable zero-order-hold step at this state (s) */
} pmlm_control_output;

/* control, eq (25): BoundError (y or y_ref outside the bounds, constrained only). */
pmlm_status pmlm_control(const pmlm_controller_params *cp, pmlm_real y, pmlm_real y_dot,
                         pmlm_real y_ref, pmlm_real y_ref_dot, pmlm_real y_ref_ddot,
                         pmlm_control_output *out, pmlm_error *err);
/* end export */

pmlm_real pmlm_rho_bound(const pmlm_controller_params *cp, pmlm_real g, pmlm_real q,
                         pmlm_real x, pmlm_real x_dot, pmlm_real a_ref);
pmlm_real pmlm_inertia(pmlm_real R, pmlm_real m, pmlm_real kf, pmlm_real g);
pmlm_real pmlm_damping(pmlm_real ke, pmlm_real g);
pmlm_real pmlm_h_stable(const pmlm_controller_params *cp, pmlm_real Hn, pmlm_real Cn,
                        pmlm_real rho);
pmlm_real pmlm_h_stable_rate(const pmlm_controller_params *cp, pmlm_real Hn, pmlm_real dHn,
                             pmlm_real Cn, pmlm_real rho, pmlm_real drho);
pmlm_status pmlm_control_rates(const pmlm_controller_params *cp, pmlm_real y, pmlm_real y_dot,
                               pmlm_real y_ref, pmlm_real y_ref_dot, pmlm_real y_ref_ddot,
                               pmlm_real d_y, pmlm_real d_y_dot, pmlm_real d_y_ref,
                               pmlm_real d_y_ref_dot, pmlm_real d_y_ref_ddot,
                               const pmlm_control_output *base, pmlm_control_output *out,
                               pmlm_error *err);

#endif
