/* Twin of pmlm_model/core/errors.py: the messages of ParameterError, MassError and
   BoundError, each value written as Python's repr(float). */
#include "errors.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* export */
/* repr(x) of a Python float: the shortest digits that read back as x (the nearest such,
   or where the nearest p digits do not read back, as at a power of two, a neighbour one
   unit away), in Python's layout (exponent form when the decimal point is before the
   4th zero or past 16 digits). */
void pmlm_repr(double x, char *out)
{
    char buf[40], digits[24];
    int p, nd = 0, e = 0, decpt, i, k = 0, delta;
    unsigned long long mant = 0, cand;
    double ax = fabs(x);
    if (x != x) {
        strcpy(out, "nan");
        return;
    }
    if (signbit(x))
        out[k++] = '-';
    if (ax == HUGE_VAL) {
        strcpy(out + k, "inf");
        return;
    }
    if (ax == 0.0) {
        strcpy(out + k, "0.0");
        return;
    }
    for (p = 1; p <= 17; p++) {
        const char *s;
        snprintf(buf, sizeof buf, "%.*e", p - 1, ax);
        mant = 0;
        for (s = buf; *s != 'e'; s++)
            if (*s != '.')
                mant = 10 * mant + (unsigned long long)(*s - '0');
        e = atoi(s + 1) - (p - 1); /* ax ~ mant * 10^e */
        for (delta = 0; delta < 3; delta++) {
            cand = delta == 0 ? mant : delta == 1 ? mant + 1 : mant - 1;
            if (cand == 0)
                continue;
            snprintf(buf, sizeof buf, "%llue%d", cand, e);
            if (strtod(buf, NULL) == ax)
                goto found;
        }
    }
    cand = mant; /* not reached: 17 digits always read back */
found:
    nd = snprintf(digits, sizeof digits, "%llu", cand);
    decpt = nd + e;
    while (nd > 1 && digits[nd - 1] == '0')
        nd--;
    if (decpt <= -4 || decpt > 16) {
        out[k++] = digits[0];
        if (nd > 1) {
            out[k++] = '.';
            for (i = 1; i < nd; i++)
                out[k++] = digits[i];
        }
        snprintf(out + k, 16, "e%c%02d", decpt - 1 < 0 ? '-' : '+', abs(decpt - 1));
        return;
    }
    if (decpt <= 0) {
        out[k++] = '0';
        out[k++] = '.';
        for (i = 0; i < -decpt; i++)
            out[k++] = '0';
        for (i = 0; i < nd; i++)
            out[k++] = digits[i];
    } else {
        for (i = 0; i < decpt; i++)
            out[k++] = i < nd ? digits[i] : '0';
        out[k++] = '.';
        if (decpt >= nd)
            out[k++] = '0';
        for (i = decpt; i < nd; i++)
            out[k++] = digits[i];
    }
    out[k] = '\0';
}

pmlm_status pmlm_fail(pmlm_error *err, pmlm_status status, const char *format, ...)
{
    va_list args;
    if (err != NULL) {
        err->status = status;
        va_start(args, format);
        vsnprintf(err->message, sizeof err->message, format, args);
        va_end(args);
    }
    return status;
}

/* ParameterError(field, value, expected). */
pmlm_status pmlm_parameter_error(pmlm_error *err, const char *field, double value,
                                 const char *expected)
{
    char v[32];
    pmlm_repr(value, v);
    return pmlm_fail(err, PMLM_PARAMETER_ERROR, "parameter %s = %s is invalid: expected %s",
                     field, v, expected);
}
/* end export */

/* MassError(t, m_t). */
pmlm_status pmlm_mass_error(pmlm_error *err, double t, double m_t)
{
    char a[32], b[32];
    pmlm_repr(m_t, a);
    pmlm_repr(t, b);
    return pmlm_fail(err, PMLM_MASS_ERROR,
                     "mass m(t) = %s kg is not positive at t = %s s "
                     "(m + dm_amp*sin(dm_freq*t) must stay > 0; reduce dm_amp or the run length)",
                     a, b);
}

/* export */
/* BoundError(name, value, y_min, y_max). */
pmlm_status pmlm_bound_error(pmlm_error *err, const char *name, double value,
                             double y_min, double y_max)
{
    char a[32], b[32], c[32];
    pmlm_repr(value, a);
    pmlm_repr(y_min, b);
    pmlm_repr(y_max, c);
    return pmlm_fail(err, PMLM_BOUND_ERROR,
                     "%s = %s m is outside the open interval (y_min, y_max) = (%s, %s) m",
                     name, a, b, c);
}
/* end export */
