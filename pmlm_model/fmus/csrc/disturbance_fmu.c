/* Disturbance FMU: fmu_src/disturbance.py over the C twin of core.PulseTrain, with
   core.disturbance.parse_times (text to sorted start times) written here. */
#include <stdlib.h>
#include <string.h>

#include "disturbance.h"
#include "model.h"
#include "stateless.h"

typedef struct {
    pmlm_pulse_train pt;
    pmlm_real times[];
} params;

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* core.disturbance.parse_times: numbers separated by commas or spaces, sorted. */
static pmlm_status parse_times(const char *text, pmlm_real **times, int *n, pmlm_error *err)
{
    size_t len = strlen(text);
    char *copy = malloc(len + 1), *p, *end, quoted[PMLM_MESSAGE_SIZE - 100];
    int count = 0, bad = 0, nonfinite = 0;
    pmlm_real *out = malloc((len / 2 + 1) * sizeof *out);
    if (!copy || !out) {
        free(copy);
        free(out);
        return pmlm_fail(err, PMLM_PARAMETER_ERROR, "out of memory");
    }
    memcpy(copy, text, len + 1);
    for (p = copy; *p; p++)
        if (*p == ',')
            *p = ' ';
    for (p = strtok(copy, " \t\n\r\f\v"); p; p = strtok(NULL, " \t\n\r\f\v")) {
        double x = strtod(p, &end);
        if (end == p || *end || strpbrk(p, "xX"))
            bad = 1;
        else {
            nonfinite |= !isfinite(x);
            out[count++] = x;
        }
    }
    free(copy);
    if (bad || nonfinite) {
        free(out);
        pmlm_str_repr(text, quoted, sizeof quoted);
        return pmlm_fail(err, PMLM_PARAMETER_ERROR, "parameter start_times = %s is invalid: "
                         "expected %s", quoted,
                         bad ? "numbers separated by commas or spaces" : "finite numbers");
    }
    qsort(out, count, sizeof *out, cmp);
    *times = out;
    *n = count;
    return PMLM_OK;
}

void *model_parameters(Instance *comp, pmlm_error *err)
{
    pmlm_real *times;
    int n;
    params *p;
    if (parse_times(comp->val[VR_start_times].s, &times, &n, err) != PMLM_OK)
        return NULL;
    p = malloc(sizeof *p + (n + 1) * sizeof(pmlm_real));
    if (!p) {
        free(times);
        return NULL;
    }
    memcpy(p->times, times, n * sizeof(pmlm_real));
    free(times);
    p->pt.start_times = p->times;
    p->pt.n_starts = n;
    p->pt.width = comp->val[VR_width].r;
    p->pt.amplitude = comp->val[VR_amplitude].r;
    p->pt.alternate = comp->val[VR_alternate].i != 0;
    p->pt.shape = comp->val[VR_shape].i;
    if (pmlm_pulse_train_check(&p->pt, err) != PMLM_OK) {
        free(p);
        return NULL;
    }
    return p;
}

void model_free_parameters(void *po) { free(po); }

pmlm_status model_outputs(Instance *comp, const void *po, double *out, pmlm_error *err)
{
    (void)err;
    out[0] = pmlm_pulse_train_force(&((const params *)po)->pt, comp->t);
    return PMLM_OK;
}

int model_next_event(Instance *comp, const void *po, double t, double *next)
{
    const pmlm_pulse_train *pt = &((const params *)po)->pt;
    pmlm_real *points = malloc((2 * (size_t)pt->n_starts + 1) * sizeof *points);
    int n, found;
    (void)comp;
    if (!points)
        return 0;
    n = pmlm_pulse_train_breakpoints(pt, points);
    found = pmlm_next_breakpoint(points, n, t, next);
    free(points);
    return found;
}
