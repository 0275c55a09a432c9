/* The model interface shared by the core (cosimulation.c) and each model file
   (plant_fmu.c, ...): the instance, the variable table of config.h and the hooks. */
#ifndef PMLM_MODEL_H
#define PMLM_MODEL_H

#include "errors.h"

/* T_ENUM: an Enumeration (FMI 3.0's Int64 family; an Integer in FMI 2.0) */
enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING, T_ENUM };
enum { C_PARAMETER, C_INPUT, C_OUTPUT };
enum { M_INSTANTIATED, M_INITIALIZATION, M_STEP, M_TERMINATED };

/* One row of an interface table (pmlm_model/interfaces), as config.h writes it. */
typedef struct {
    const char *name;
    int type, causality, enumeration;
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

struct Instance;
/* A standard's logger: status, category and the message as it is. */
typedef void (*pmlm_log)(const struct Instance *, int status, const char *category,
                         const char *message);

typedef struct Instance {
    char *name;
    int fmi;                      /* the standard: 2 or 3 (its adapter's rules) */
    int me;                       /* a Model Exchange instance */
    pmlm_log logger;
    void *env;                    /* the importer's environment */
    void (*callback)(void);       /* its logger (the standard's type) */
    double t;
    int mode, initialized;
    int logging_on, warnings_listed; /* SetDebugLogging: messages below Error pass if both */
    pmlm_value val[N_VARIABLES];
    char *bad[N_BAD];
    unsigned long bad_seq[N_BAD], seq;
    char *init_error, *refused, *out_error;
    int out_retry;
    int have_vals;                /* a point exists: vals[j] is valid where known[j] */
    int known[N_OUTPUTS + 1];
    double vals[N_OUTPUTS + 1], last[N_OUTPUTS + 1];
    void *po;                     /* the core's parameter object (model_parameters) */
    int has_der[N_VARIABLES];     /* the rates of Real inputs for the next doStep */
    double der[N_VARIABLES];
    /* the model's own state: a controller's "above" (flag); a plant's y, y_dot, h_next
       (xs) and whether h_next is set */
    int flag, has_h_next;
    double xs[3];
} Instance;

/* Build and check the core's parameter object from comp->val (Python _parameters());
   return it, or NULL with err set. */
void *model_parameters(Instance *comp, pmlm_error *err);
void model_free_parameters(void *po);
/* Every output at the current point, in table order (_compute_all). */
pmlm_status model_outputs(Instance *comp, const void *po, double *out, pmlm_error *err);

/* _initialize, once the parameters are valid (at exitInitializationMode). */
pmlm_status model_initialize(Instance *comp, const void *po, pmlm_error *err);
/* _fresh_outputs: set vals[j] and known[j] = 1 for the outputs known at a new point. */
void model_fresh_outputs(Instance *comp, double *vals, int *known);
/* _shorter_step_may_succeed for a core error of model_outputs. */
int model_shorter_step(const pmlm_error *err);
/* _step: advance from t to t + h; on failure *retry says whether a shorter step may pass. */
pmlm_status model_step(Instance *comp, double t, double h, pmlm_error *err, int *retry);
/* _output_rates_of: the time derivatives of outputs at the current point, by slot.
   The rates of the outputs vr[0..n) must be set (by output slot); others may be. */
pmlm_status model_output_rates(Instance *comp, const void *po, const unsigned int *vr,
                               size_t n, double *rates, pmlm_error *err);
/* Model Exchange: the N_STATES continuous states (config.h; _state_values), the host's
   states (set_continuous_states), their derivatives (_derivatives), the first time event
   after t (_next_event: 1 and *next, or 0 if none). */
void model_states(const Instance *comp, double *x);
void model_set_states(Instance *comp, const double *x);
pmlm_status model_derivatives(Instance *comp, const void *po, double *dx, pmlm_error *err);
int model_next_event(Instance *comp, const void *po, double t, double *next);
/* For model_next_event: the first of points[0..n) after t (model.next_breakpoint). */
int pmlm_next_breakpoint(const double *points, int n, double t, double *next);
/* 0: the outputs depend on the inputs and parameters only (not on time or state). */
extern const int MODEL_TIME_DEPENDENT_OUTPUTS;

/* From the glue, for the model files: the outputs at the current point (computed once),
   the parameter object (_params()), a warning logged as the Python FMUs log it, the
   rate of an input for this doStep. */
double pmlm_output(Instance *comp, int slot);
/* An output at the current point for a model's step (_output_value): PMLM_OK, or the
   reason the outputs cannot be computed in err and whether a shorter step may pass. */
pmlm_status pmlm_step_output(Instance *comp, int slot, double *x, pmlm_error *err,
                             int *retry);
const void *pmlm_params(Instance *comp, pmlm_error *err);
/* Python's repr of a str, in out (size bytes). */
void pmlm_str_repr(const char *s, char *out, size_t size);
void pmlm_warning(Instance *comp, const char *format, ...);
double pmlm_rate(const Instance *comp, int vr, double otherwise);

#endif
