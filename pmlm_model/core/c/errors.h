/* Twin of pmlm_model/core/errors.py: the core's exceptions as status codes that carry
   the core's message text (the same words, values written as Python's repr). */
#ifndef PMLM_ERRORS_H
#define PMLM_ERRORS_H

/* export */
#include <stddef.h>
#include <tgmath.h>

/* The number type of every twin: double (bit-identical to the core), or float for a
   single-precision build (-DPMLM_REAL=float). */
#ifndef PMLM_REAL
#define PMLM_REAL double
#endif
typedef PMLM_REAL pmlm_real;

/* Which exception of core/errors.py a call raised (PMLM_OK: none). */
typedef enum {
    PMLM_OK = 0,
    PMLM_PARAMETER_ERROR = 1,   /* ParameterError */
    PMLM_MASS_ERROR = 2,        /* MassError */
    PMLM_BOUND_ERROR = 3,       /* BoundError */
    PMLM_INTEGRATION_ERROR = 4  /* integrator.IntegrationError */
} pmlm_status;

#define PMLM_MESSAGE_SIZE 512

/* The status and the exception's str(); a NULL pmlm_error* is allowed everywhere. */
typedef struct {
    pmlm_status status;
    char message[PMLM_MESSAGE_SIZE];
} pmlm_error;

/* Return the status of a call that failed (Python: the exception propagates). */
#define PMLM_CHECK(call)                                                                   \
    do {                                                                                   \
        pmlm_status st_ = (call);                                                          \
        if (st_ != PMLM_OK)                                                                \
            return st_;                                                                    \
    } while (0)
/* end export */

void pmlm_repr(double x, char *out);
pmlm_status pmlm_fail(pmlm_error *err, pmlm_status status, const char *format, ...);
pmlm_status pmlm_parameter_error(pmlm_error *err, const char *field, double value,
                                 const char *expected);
pmlm_status pmlm_mass_error(pmlm_error *err, double t, double m_t);
pmlm_status pmlm_bound_error(pmlm_error *err, const char *name, double value,
                             double y_min, double y_max);

#endif
