/* Twin of pmlm_model/core/disturbance.py (the pulses of Sec. V-B). */
#include "disturbance.h"

#include <string.h>

/* PulseTrain.__post_init__ (start_times repr as Python's tuple). */
pmlm_status pmlm_pulse_train_check(const pmlm_pulse_train *pt, pmlm_error *err)
{
    char text[PMLM_MESSAGE_SIZE - 80], one[32];
    int i, bad = 0;
    size_t k;
    if (!(isfinite(pt->width) && pt->width > 0.0))
        return pmlm_parameter_error(err, "width", pt->width, "a finite value > 0");
    if (!isfinite(pt->amplitude))
        return pmlm_parameter_error(err, "amplitude", pt->amplitude, "a finite number");
    if (pt->shape != PMLM_RECTANGULAR && pt->shape != PMLM_RAISED_COSINE)
        return pmlm_fail(err, PMLM_PARAMETER_ERROR, "parameter shape = %d is invalid: expected "
                         "0 (rectangular) or 1 (raised cosine)", pt->shape);
    for (i = 0; i < pt->n_starts; i++)
        bad |= !isfinite(pt->start_times[i]);
    if (!bad)
        return PMLM_OK;
    strcpy(text, "(");
    for (i = 0; i < pt->n_starts; i++) {
        pmlm_repr(pt->start_times[i], one);
        k = strlen(text);
        if (k + strlen(one) + 4 >= sizeof text)
            break;
        strcat(strcat(text, i ? ", " : ""), one);
    }
    strcat(text, pt->n_starts == 1 ? ",)" : ")");
    return pmlm_fail(err, PMLM_PARAMETER_ERROR,
                     "parameter start_times = %s is invalid: expected finite numbers", text);
}

/* PulseTrain.force: F_ext(t) in N. */
pmlm_real pmlm_pulse_train_force(const pmlm_pulse_train *pt, pmlm_real t)
{
    pmlm_real total = 0.0, tau, a;
    int i;
    for (i = 0; i < pt->n_starts; i++) {
        tau = t - pt->start_times[i];
        if (0.0 <= tau && tau < pt->width) {
            a = (pt->alternate && i % 2) ? -pt->amplitude : pt->amplitude;
            if (pt->shape == PMLM_RAISED_COSINE)
                a *= 0.5 * (1.0 - cos(2.0 * PMLM_PI * tau / pt->width));
            total += a;
        }
    }
    return total;
}

/* PulseTrain.breakpoints: the pulses' start and end times, sorted, each once, in out
   (room for 2 n_starts); their count. */
int pmlm_pulse_train_breakpoints(const pmlm_pulse_train *pt, pmlm_real *out)
{
    int i, j, n = 0, k;
    pmlm_real t[2];
    for (i = 0; i < pt->n_starts; i++) {
        t[0] = pt->start_times[i];
        t[1] = pt->start_times[i] + pt->width;
        for (k = 0; k < 2; k++) {
            for (j = 0; j < n && out[j] < t[k]; j++)
                ;
            if (j < n && out[j] == t[k])
                continue;
            memmove(out + j + 1, out + j, (size_t)(n - j) * sizeof *out);
            out[j] = t[k];
            n++;
        }
    }
    return n;
}
