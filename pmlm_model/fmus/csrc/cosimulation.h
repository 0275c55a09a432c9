/* The standard-free core of every compiled PMLM FMU (cosimulation.c): the instance, the
   values and their refusals, the outputs, doStep, input and output derivatives and the
   FMU state, in the rules and words of the Python FMUs (fmu_src/model.py and the adapter
   of the instance's standard: fmu_src/fmi2.py or fmu_src/fmi3.py). fmi2Functions.c and
   fmi3Functions.c are the entry points of the two standards over it. Every function
   returns an FMI status: the numbers are the same in FMI 2.0 and 3.0. */
#ifndef PMLM_COSIMULATION_H
#define PMLM_COSIMULATION_H

#include <stddef.h>

#include "model.h"

enum { S_OK, S_WARNING, S_DISCARD, S_ERROR, S_FATAL };

/* A new instance of standard `fmi` (2 or 3) that logs through `log` (NULL: no memory). */
Instance *pmlm_instantiate(const char *name, int fmi, int logging_on, pmlm_log logger,
                           void *env, void (*callback)(void));
void pmlm_free_instance(Instance *c);
void pmlm_reset(Instance *c);
void pmlm_set_debug_logging(Instance *c, int on, size_t n, const char *const categories[]);
/* The start time (fmi2SetupExperiment, fmi3EnterInitializationMode's startTime). */
void pmlm_start_time(Instance *c, double start);
int pmlm_enter_initialization(Instance *c);
int pmlm_exit_initialization(Instance *c);
int pmlm_terminate(Instance *c);

/* One value of type `type` (T_REAL ...; in FMI 3.0 T_ENUM: an Enumeration's Int64) by
   value reference (FMI 3.0: N_VARIABLES is the time); refusals logged in the standard's
   words. */
void pmlm_get(Instance *c, int type, unsigned int vr, pmlm_value *out);
void pmlm_set(Instance *c, int type, unsigned int vr, pmlm_value value);

int pmlm_do_step(Instance *c, double t, double h);
int pmlm_set_input_derivatives(Instance *c, const char *call, const unsigned int vr[],
                               size_t n, const int order[], const double value[]);
int pmlm_get_output_derivatives(Instance *c, const char *call, const unsigned int vr[],
                                size_t n, const int order[], double value[]);
/* Log `what` (a function this FMU does not provide) as a fault: S_ERROR. */
int pmlm_unsupported(Instance *c, const char *what);

/* FMU states; `call` names the function in messages. */
int pmlm_get_state(Instance *c, void **state);
int pmlm_set_state(Instance *c, const char *call, const void *state);
void pmlm_free_state(void **state);
size_t pmlm_state_size(const void *state);
int pmlm_serialize_state(const void *state, char *data, size_t size);
int pmlm_deserialize_state(Instance *c, const char *call, const char *data, size_t size,
                           void **state);

/* Model Exchange (model.py): the time, the continuous states, their derivatives and
   nominals, the time events. */
int pmlm_set_time(Instance *c, double t);
int pmlm_get_continuous_states(Instance *c, double x[], size_t n);
int pmlm_set_continuous_states(Instance *c, const double x[], size_t n);
int pmlm_get_derivatives(Instance *c, double dx[], size_t n);
int pmlm_get_nominals(Instance *c, double x[], size_t n);
int pmlm_update_discrete_states(Instance *c, int *next_defined, double *next);

#endif
