/* The model interface shared by fmi2Functions.c and each model file (trajectory_fmu.c,
   disturbance_fmu.c): the instance, the variable table of config.h and three hooks. */
#ifndef PMLM_MODEL_H
#define PMLM_MODEL_H

#include "errors.h"

enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING };
enum { C_PARAMETER, C_INPUT, C_OUTPUT };
enum { M_INSTANTIATED, M_INITIALIZATION, M_STEP, M_TERMINATED };

/* One row of an interface table (pmlm_model/interfaces), as config.h writes it. */
typedef struct {
    const char *name;
    int type, causality;
    double start_real;
    int start_int;
    const char *start_string;
    int has_min, has_max;
    double min, max;
} pmlm_var;

typedef struct {
    double r;
    int i;
    char *s;
} pmlm_value;

#include "config.h"

/* The refused values (Python's dict _bad): one slot per variable and one for startTime,
   the oldest first (seq). */
#define N_BAD (N_VARIABLES + 1)

typedef struct Instance {
    char *name;
    void *logger_env;
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    double t;
    int mode, initialized;
    pmlm_value val[N_VARIABLES];
    char *bad[N_BAD];
    unsigned long bad_seq[N_BAD], seq;
    char *init_error, *refused, *out_error;
    int out_retry;
    int have_vals;                /* the outputs at this point are computed */
    double vals[N_OUTPUTS + 1], last[N_OUTPUTS + 1];
    void *po;                     /* the core's parameter object (model_parameters) */
} Instance;

/* Build and check the core's parameter object from comp->val (Python _parameters());
   return it, or NULL with err set. */
void *model_parameters(Instance *comp, pmlm_error *err);
void model_free_parameters(void *po);
/* Every output at the current point, in table order (_compute_all). */
pmlm_status model_outputs(Instance *comp, const void *po, double *out, pmlm_error *err);

#endif
