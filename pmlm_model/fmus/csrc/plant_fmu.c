/* PMLMPlant FMU: fmu_src/pmlm_plant.py over the C twins of core.PlantParams,
   core.check_numerics, core.plant_step_values (RODAS3 with its next first sub-step in the
   FMU state, or RK4; inputs ramped when their rates are set), core.acceleration,
   core.friction_force, core.ripple_force, core.mass and core.plant_rates. */
#include <stdlib.h>

#include "integrator.h"
#include "model.h"

const int MODEL_TIME_DEPENDENT_OUTPUTS = 1;

void *model_parameters(Instance *comp, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    pmlm_plant_params *p = malloc(sizeof *p);
    if (!p)
        return NULL;
    p->m = v[VR_m].r;
    p->dm_amp = v[VR_dm_amp].r;
    p->dm_freq = v[VR_dm_freq].r;
    p->R = v[VR_R].r;
    p->kf = v[VR_kf].r;
    p->ke = v[VR_ke].r;
    p->fv = v[VR_fv].r;
    p->fs = v[VR_fs].r;
    p->fc = v[VR_fc].r;
    p->vs = v[VR_vs].r;
    p->A1 = v[VR_A1].r;
    p->A2 = v[VR_A2].r;
    p->A3 = v[VR_A3].r;
    p->w = v[VR_w].r;
    p->v_eps = v[VR_v_eps].r;
    if (pmlm_plant_params_check(p, err) != PMLM_OK ||
        pmlm_check_numerics(v[VR_h_int].r, v[VR_integrator].i, v[VR_tolerance].r, err) !=
            PMLM_OK) {
        free(p);
        return NULL;
    }
    return p;
}

void model_free_parameters(void *po) { free(po); }

/* _state: (y, y_dot), the initial values until initialised. */
static void state(const Instance *c, double *y, double *y_dot)
{
    *y = c->initialized ? c->xs[0] : c->val[VR_y0].r;
    *y_dot = c->initialized ? c->xs[1] : c->val[VR_y_dot0].r;
}

int model_shorter_step(const pmlm_error *err) { return err->status == PMLM_INTEGRATION_ERROR; }

pmlm_status model_initialize(Instance *comp, const void *po, pmlm_error *err)
{
    double m_t;
    PMLM_CHECK(pmlm_mass(po, comp->t, &m_t, err));
    comp->xs[0] = comp->val[VR_y0].r;
    comp->xs[1] = comp->val[VR_y_dot0].r;
    comp->has_h_next = 0;
    return PMLM_OK;
}

void model_fresh_outputs(Instance *comp, double *vals, int *known)
{
    state(comp, &vals[VR_y - VR_y], &vals[VR_y_dot - VR_y]);
    known[VR_y - VR_y] = known[VR_y_dot - VR_y] = 1;
}

pmlm_status model_outputs(Instance *comp, const void *po, double *out, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    double y, y_dot;
    state(comp, &y, &y_dot);
    out[0] = y;
    out[1] = y_dot;
    PMLM_CHECK(pmlm_acceleration(po, comp->t, y, y_dot, v[VR_v].r, v[VR_F_ext].r, &out[2],
                                 err));
    out[3] = pmlm_friction_force(po, y_dot);
    out[4] = pmlm_ripple_force(po, y);
    return pmlm_mass(po, comp->t, &out[5], err);
}

/* Only y's and y_dot's: y_dot and the acceleration; any other: core.plant_rates. */
pmlm_status model_output_rates(Instance *comp, const void *po, const unsigned int *vr,
                               size_t n, double *rates, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    double y, y_dot;
    size_t k;
    int only_state = 1;
    state(comp, &y, &y_dot);
    for (k = 0; k < n; k++)
        only_state &= vr[k] == VR_y || vr[k] == VR_y_dot;
    if (only_state) {
        rates[0] = y_dot;
        return pmlm_acceleration(po, comp->t, y, y_dot, v[VR_v].r, v[VR_F_ext].r, &rates[1],
                                 err);
    }
    return pmlm_plant_rates(po, comp->t, y, y_dot, v[VR_v].r, v[VR_F_ext].r,
                            pmlm_rate(comp, VR_v, 0.0), pmlm_rate(comp, VR_F_ext, 0.0), rates,
                            err);
}

pmlm_status model_step(Instance *comp, double t, double h, pmlm_error *err, int *retry)
{
    pmlm_value *v = comp->val;
    double y, y_dot, out[3], v_dot, F_dot;
    int has_h_next = 0;
    pmlm_status st;
    const void *po = pmlm_params(comp, err);
    if (!po)
        return err->status;
    state(comp, &y, &y_dot);
    v_dot = pmlm_rate(comp, VR_v, 0.0);
    F_dot = pmlm_rate(comp, VR_F_ext, 0.0);
    st = pmlm_plant_step_values(po, t, y, y_dot, v[VR_v].r, v[VR_F_ext].r, h,
                                v[VR_h_int].r, v[VR_integrator].i, v[VR_tolerance].r,
                                comp->has_h_next ? &comp->xs[2] : NULL, v_dot, F_dot, out,
                                &has_h_next, err);
    if (st != PMLM_OK) {
        *retry = model_shorter_step(err);
        return st;
    }
    if (!(isfinite(out[0]) && isfinite(out[1]))) {
        char a[32], b[32], c[32], d[32];
        pmlm_repr(t, a);
        pmlm_repr(t + h, b);
        pmlm_repr(out[0], c);
        pmlm_repr(out[1], d);
        *retry = 1;
        return pmlm_fail(err, PMLM_INTEGRATION_ERROR, "the %s integration over [%s, %s] s "
                         "gave a non-finite state (y = %s m, y_dot = %s m/s); reduce h_int",
                         v[VR_integrator].i == PMLM_RODAS3 ? "RODAS3" : "RK4", a, b, c, d);
    }
    comp->xs[0] = out[0];
    comp->xs[1] = out[1];
    if (has_h_next) {
        comp->xs[2] = out[2];
        comp->has_h_next = 1;
    }
    if (v_dot != 0.0 || F_dot != 0.0) {
        pmlm_ramp_inputs r;
        r.t0 = t;
        r.v = v[VR_v].r;
        r.F_ext = v[VR_F_ext].r;
        r.v_dot = v_dot;
        r.F_dot = F_dot;
        pmlm_ramp_at(&r, t + h, &v[VR_v].r, &v[VR_F_ext].r);
    }
    return PMLM_OK;
}

/* Model Exchange: the states (y, y_dot); their derivatives y_dot and core.acceleration. */
void model_states(const Instance *comp, double *x) { state(comp, &x[0], &x[1]); }

void model_set_states(Instance *comp, const double *x)
{
    comp->xs[0] = x[0];
    comp->xs[1] = x[1];
}

pmlm_status model_derivatives(Instance *comp, const void *po, double *dx, pmlm_error *err)
{
    const pmlm_value *v = comp->val;
    double y, y_dot;
    state(comp, &y, &y_dot);
    dx[0] = y_dot;
    return pmlm_acceleration(po, comp->t, y, y_dot, v[VR_v].r, v[VR_F_ext].r, &dx[1], err);
}

int model_next_event(Instance *comp, const void *po, double t, double *next)
{
    (void)comp;
    (void)po;
    (void)t;
    (void)next;
    return 0;
}
