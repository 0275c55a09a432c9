/* FMI 2.0 co-simulation glue, written once for every compiled PMLM FMU.

   The rules and the message texts are those of the Python FMUs (fmu_src/model.py, fmu_src/fmi2.py and each model):
   every fault is logged as "<model> '<instance>' at t = <t> s: <what>" with status
   fmi2Error, category logStatusError; a refused value keeps the previous one and makes
   exitInitializationMode and doStep fail until corrected; a refused call (a fixed
   parameter or an output set, an unknown value reference, a foreign FMU state) makes the
   next doStep fail. The model file supplies the parameter object and the outputs
   (model.h); the variables come from the generated config.h. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#if defined(_WIN32)
#define FMI2_EXPORT __declspec(dllexport)
#else
#define FMI2_EXPORT __attribute__((visibility("default")))
#endif

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum {
    fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
} fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status,
                                   fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define STATE_FORMAT 1
#define TIME_TOLERANCE 1e-9
#define MSG 1024

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static char *dup(const char *s)
{
    size_t n = strlen(s ? s : "") + 1;
    char *d = malloc(n);
    if (d)
        memcpy(d, s ? s : "", n);
    return d;
}

static void set_str(char **slot, char *s)
{
    free(*slot);
    *slot = s;
}

/* Python's repr of a str (quotes and backslashes escaped). */
void pmlm_str_repr(const char *s, char *out, size_t size)
{
    char q = strchr(s, '\'') && !strchr(s, '"') ? '"' : '\'';
    size_t k = 0;
    out[k++] = q;
    for (; *s && k + 4 < size; s++) {
        if (*s == '\\' || *s == q)
            out[k++] = '\\';
        out[k++] = *s;
    }
    out[k++] = q;
    out[k] = 0;
}

/* repr() of a value of variable type `type`. */
static void value_repr(int type, const pmlm_value *v, char *out, size_t size)
{
    if (type == T_REAL)
        pmlm_repr(v->r, out);
    else if (type == T_INTEGER)
        snprintf(out, size, "%d", v->i);
    else if (type == T_BOOLEAN)
        snprintf(out, size, "%s", v->i ? "True" : "False");
    else
        pmlm_str_repr(v->s ? v->s : "", out, size);
}

/* FMI 2.0's logger takes a printf format: pass the message with each '%' doubled. */
static void log_msg(const Instance *c, int status, const char *category, const char *msg)
{
    char *esc;
    size_t i, j = 0, n = strlen(msg);
    if (!c->logger)
        return;
    esc = malloc(2 * n + 1);
    if (!esc)
        return;
    for (i = 0; i < n; i++) {
        esc[j++] = msg[i];
        if (msg[i] == '%')
            esc[j++] = '%';
    }
    esc[j] = 0;
    c->logger(c->logger_env, c->name, status, category, esc);
    free(esc);
}

/* _error: log "<model> '<instance>' at t = <t> s: <what>" (fmi2Error); return a copy. */
static char *fault(Instance *c, const char *format, ...)
{
    char what[MSG], t[32], *msg;
    size_t n;
    va_list ap;
    va_start(ap, format);
    vsnprintf(what, sizeof what, format, ap);
    va_end(ap);
    pmlm_repr(c->t, t);
    n = strlen(MODEL_NAME) + strlen(c->name) + strlen(t) + strlen(what) + 32;
    msg = malloc(n);
    if (!msg)
        return NULL;
    snprintf(msg, n, "%s '%s' at t = %s s: %s", MODEL_NAME, c->name, t, what);
    log_msg(c, fmi2Error, "logStatusError", msg);
    return msg;
}

/* _refuse: log a refused call; the next doStep fails with it. */
#define REFUSE(c, ...) set_str(&(c)->refused, fault((c), __VA_ARGS__))

static void drop_bad(Instance *c, int slot) { set_str(&c->bad[slot], NULL); }

static void mark_bad(Instance *c, int slot, char *msg)
{
    set_str(&c->bad[slot], msg);
    c->bad_seq[slot] = ++c->seq;
}

/* The oldest refused value's message (next(iter(self._bad.values()))), or NULL. */
static const char *first_bad(const Instance *c)
{
    const char *m = NULL;
    unsigned long best = 0;
    int k;
    for (k = 0; k < N_BAD; k++)
        if (c->bad[k] && (!m || c->bad_seq[k] < best)) {
            m = c->bad[k];
            best = c->bad_seq[k];
        }
    return m;
}

static void invalidate(Instance *c)
{
    if (c->po)
        model_free_parameters(c->po);
    c->po = NULL;
}

static void set_mode(Instance *c, int mode)
{
    c->mode = mode;
    c->initialized = (mode == M_STEP || mode == M_TERMINATED) && !c->init_error;
}

/* _params(): the parameter object, built once; NULL with err set. */
static void *params(Instance *c, pmlm_error *err)
{
    if (!c->po)
        c->po = model_parameters(c, err);
    return c->po;
}

/* _new_point: the outputs of a new point, none computed but what the model knows at
   once (model_fresh_outputs). */
static void new_point(Instance *c)
{
    if (c->have_vals)
        return;
    c->have_vals = 1;
    memset(c->known, 0, sizeof c->known);
    set_str(&c->out_error, NULL);
    c->out_retry = 0;
    model_fresh_outputs(c, c->vals, c->known);
}

/* _output: output `slot` at the current point; the first one not known computes the
   others not yet known (once per point); a failure keeps their last finite values and
   is logged once. */
static double output(Instance *c, int slot)
{
    double out[N_OUTPUTS + 1];
    pmlm_error err;
    const void *po;
    int j, k;
    new_point(c);
    if (c->known[slot])
        return c->vals[slot];
    err.status = PMLM_OK;
    err.message[0] = 0;
    po = params(c, &err);
    if (!po || model_outputs(c, po, out, &err) != PMLM_OK) {
        for (j = 0; j < N_OUTPUTS; j++)
            if (!c->known[j]) {
                c->vals[j] = c->last[j];
                c->known[j] = 1;
            }
        c->out_retry = model_shorter_step(&err);
        c->out_error = fault(c, "%s", err.message);
        return c->vals[slot];
    }
    for (j = 0, k = -1; j < N_OUTPUTS; j++) {
        if (c->known[j])
            continue;
        if (!isfinite(out[j])) {
            if (k < 0)
                k = j;
            out[j] = c->last[j];
        } else
            c->last[j] = out[j];
        c->vals[j] = out[j];
        c->known[j] = 1;
    }
    if (k >= 0) {
        char r[32];
        int vr, n = 0;
        for (vr = 0; vr < N_VARIABLES; vr++)
            if (VARIABLES[vr].causality == C_OUTPUT && n++ == k)
                break;
        pmlm_repr(out[k] == out[k] ? out[k] : NAN, r);
        c->out_error = fault(c, "output %s = %s is not a finite number", VARIABLES[vr].name,
                             r);
    }
    return c->vals[slot];
}

double pmlm_output(Instance *c, int slot) { return output(c, slot); }

const void *pmlm_params(Instance *c, pmlm_error *err) { return params(c, err); }

void pmlm_warning(Instance *c, const char *format, ...)
{
    char what[MSG], t[32], msg[2 * MSG];
    va_list ap;
    va_start(ap, format);
    vsnprintf(what, sizeof what, format, ap);
    va_end(ap);
    pmlm_repr(c->t, t);
    snprintf(msg, sizeof msg, "%s '%s' at t = %s s: %s", MODEL_NAME, c->name, t, what);
    if (c->logging_on && c->warnings_listed)
        log_msg(c, fmi2Warning, "logStatusWarning", msg);
}

double pmlm_rate(const Instance *c, int vr, double otherwise)
{
    return c->has_der[vr] ? c->der[vr] : otherwise;
}

/* The output slot of value reference vr, or -1. */
static int out_slot(fmi2ValueReference vr)
{
    int k, n = 0;
    for (k = 0; k < N_VARIABLES; k++)
        if (VARIABLES[k].causality == C_OUTPUT) {
            if ((unsigned)k == vr)
                return n;
            n++;
        }
    return -1;
}

static void reset_values(Instance *c)
{
    int k;
    for (k = 0; k < N_VARIABLES; k++) {
        const pmlm_var *v = &VARIABLES[k];
        c->val[k].r = v->start_real;
        c->val[k].i = v->start_int;
        set_str(&c->val[k].s, v->type == T_STRING ? dup(v->start_string) : NULL);
    }
    for (k = 0; k < N_BAD; k++)
        drop_bad(c, k);
    set_str(&c->init_error, NULL);
    set_str(&c->refused, NULL);
    set_str(&c->out_error, NULL);
    c->out_retry = c->have_vals = 0;
    for (k = 0; k < N_OUTPUTS; k++)
        c->last[k] = 0.0;
    for (k = 0; k < N_VARIABLES; k++)
        c->has_der[k] = 0;
    c->flag = 0;
    invalidate(c);
    c->t = 0.0;
    set_mode(c, M_INSTANTIATED);
}

/* ---- instance --------------------------------------------------------------------- */

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String resources,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *c;
    (void)resources;
    (void)visible;
    if (!instanceName || fmuType != fmi2CoSimulation || !fmuGUID ||
        strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                              fmi2Error, "logStatusError",
                              "%s: fmi2Instantiate refused: %s", MODEL_NAME,
                              !instanceName ? "no instance name"
                              : fmuType != fmi2CoSimulation
                                  ? "this FMU supports co-simulation only"
                                  : "the GUID is not this FMU's (" MODEL_GUID ")");
        return NULL;
    }
    c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->name = dup(instanceName);
    c->logging_on = loggingOn != 0;
    c->warnings_listed = 1;
    if (functions) {
        c->logger = (void (*)(void *, const char *, int, const char *, const char *, ...))
                        functions->logger;
        c->logger_env = functions->componentEnvironment;
    }
    reset_values(c);
    return c;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component comp)
{
    Instance *c = comp;
    int k;
    if (!c)
        return;
    reset_values(c);
    for (k = 0; k < N_VARIABLES; k++)
        free(c->val[k].s);
    free(c->name);
    free(c);
}

/* Error messages always reach the logger; the others while logging is on for their
   category (all categories when none is named), as the Python FMUs' binary does. */
FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n,
                                           const fmi2String categories[])
{
    Instance *c = comp;
    size_t k;
    c->logging_on = on != 0;
    c->warnings_listed = n == 0;
    for (k = 0; k < n; k++)
        if (categories && categories[k] && strcmp(categories[k], "logStatusWarning") == 0)
            c->warnings_listed = 1;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *c = comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    c->t = startTime;
    c->have_vals = 0;
    if (!isfinite(c->t)) {
        char r[32];
        pmlm_repr(c->t, r);
        mark_bad(c, N_VARIABLES, fault(c, "startTime = %s is not finite", r));
        c->t = 0.0;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Instance *c = comp;
    if (c->mode == M_INSTANTIATED)
        set_mode(c, M_INITIALIZATION);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Instance *c = comp;
    pmlm_error err;
    set_str(&c->init_error, NULL);
    c->have_vals = 0;
    invalidate(c);
    err.message[0] = 0;
    if (!params(c, &err) || model_initialize(c, c->po, &err) != PMLM_OK)
        c->init_error = fault(c, "%s", err.message);
    set_mode(c, M_STEP);
    return c->init_error || first_bad(c) ? fmi2Error : fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component comp)
{
    set_mode(comp, M_TERMINATED);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component comp)
{
    reset_values(comp);
    return fmi2OK;
}

/* ---- get / set ---------------------------------------------------------------------- */

/* _unknown: a reference that is not a variable of this type. */
static void unknown(Instance *c, const char *call, fmi2ValueReference vr, int type)
{
    if (vr < N_VARIABLES)
        REFUSE(c, "fmi2%s%s: variable %s (value reference %u) is %s, not %s", call,
               TYPE_NAMES[type], VARIABLES[vr].name, vr, TYPE_NAMES[VARIABLES[vr].type],
               TYPE_NAMES[type]);
    else
        REFUSE(c, "fmi2%s%s: no variable has value reference %u", call, TYPE_NAMES[type], vr);
}

static fmi2Status get(Instance *c, int type, const fmi2ValueReference vr[], size_t n,
                      pmlm_value *out)
{
    size_t k;
    for (k = 0; k < n; k++) {
        memset(&out[k], 0, sizeof out[k]);
        if (vr[k] >= N_VARIABLES || VARIABLES[vr[k]].type != type) {
            unknown(c, "Get", vr[k], type);
            out[k].s = "";
        } else if (VARIABLES[vr[k]].causality == C_OUTPUT) {
            out[k].r = output(c, out_slot(vr[k]));
        } else
            out[k] = c->val[vr[k]];
    }
    return fmi2OK;
}

/* _value_setter and the output setter. */
static void set_one(Instance *c, int type, fmi2ValueReference vr, pmlm_value value)
{
    const pmlm_var *v;
    char r[MSG / 2], now[MSG / 2];
    const char *kind;
    double x;
    if (vr >= N_VARIABLES || VARIABLES[vr].type != type) {
        unknown(c, "Set", vr, type);
        return;
    }
    v = &VARIABLES[vr];
    x = type == T_REAL ? value.r : value.i;
    if (v->causality != C_OUTPUT &&
        !(v->causality == C_PARAMETER && (c->mode == M_STEP || c->mode == M_TERMINATED)) &&
        !(type == T_REAL && !isfinite(value.r)) &&
        !((type == T_REAL || type == T_INTEGER) &&
          ((v->has_min && x < v->min) || (v->has_max && x > v->max)))) {
        drop_bad(c, vr);  /* accepted: no message to write (the per-step path) */
        if (type == T_STRING)
            set_str(&c->val[vr].s, dup(value.s));
        else
            c->val[vr] = value;
        c->have_vals = 0;
        if (v->causality == C_PARAMETER)
            invalidate(c);
        return;
    }
    value_repr(type, &value, r, sizeof r);  /* refused: why, in Python's words */
    if (v->causality == C_OUTPUT) {
        REFUSE(c, "output %s cannot be set (value %s refused)", v->name, r);
        return;
    }
    kind = v->causality == C_INPUT ? "input" : "parameter";
    if (v->causality == C_PARAMETER && (c->mode == M_STEP || c->mode == M_TERMINATED)) {
        value_repr(type, &c->val[vr], now, sizeof now);
        REFUSE(c, "parameter %s is fixed: it cannot be set after exitInitializationMode "
               "(value %s refused, %s stays %s)", v->name, r, v->name, now);
        return;
    }
    if (type == T_REAL && !isfinite(value.r)) {
        mark_bad(c, vr, fault(c, "%s %s = %s is not a finite number", kind, v->name, r));
        return;
    }
    if (type == T_REAL || type == T_INTEGER) {
        char b[32];
        if (v->has_min && x < v->min) {
            if (type == T_REAL)
                pmlm_repr(v->min, b);
            else
                snprintf(b, sizeof b, "%d", (int)v->min);
            mark_bad(c, vr, fault(c, "parameter %s = %s is invalid: expected a value >= %s "
                                  "(its min)", v->name, r, b));
            return;
        }
        if (v->has_max && x > v->max) {
            if (type == T_REAL)
                pmlm_repr(v->max, b);
            else
                snprintf(b, sizeof b, "%d", (int)v->max);
            mark_bad(c, vr, fault(c, "parameter %s = %s is invalid: expected a value <= %s "
                                  "(its max)", v->name, r, b));
            return;
        }
    }
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[],
                                   size_t n, fmi2Real value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v;
        get(comp, T_REAL, &vr[k], 1, &v);
        value[k] = v.r;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[],
                                      size_t n, fmi2Integer value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v;
        get(comp, T_INTEGER, &vr[k], 1, &v);
        value[k] = v.i;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[],
                                      size_t n, fmi2Boolean value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v;
        get(comp, T_BOOLEAN, &vr[k], 1, &v);
        value[k] = v.i;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[],
                                     size_t n, fmi2String value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v;
        get(comp, T_STRING, &vr[k], 1, &v);
        value[k] = v.s ? v.s : "";
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[],
                                   size_t n, const fmi2Real value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v = {0.0, 0, NULL};
        v.r = value[k];
        set_one(comp, T_REAL, vr[k], v);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[],
                                      size_t n, const fmi2Integer value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v = {0.0, 0, NULL};
        v.i = value[k];
        set_one(comp, T_INTEGER, vr[k], v);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[],
                                      size_t n, const fmi2Boolean value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v = {0.0, 0, NULL};
        v.i = value[k] != 0;
        set_one(comp, T_BOOLEAN, vr[k], v);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[],
                                     size_t n, const fmi2String value[])
{
    size_t k;
    for (k = 0; k < n; k++) {
        pmlm_value v = {0.0, 0, NULL};
        v.s = (char *)(value[k] ? value[k] : "");
        set_one(comp, T_STRING, vr[k], v);
    }
    return fmi2OK;
}

/* ---- doStep ------------------------------------------------------------------------- */

/* _step_refusal: why this doStep cannot run (NULL: it can); *own: the text is to free. */
static const char *step_refusal(Instance *c, double t, double h, char *buf, char **own)
{
    const char *pending;
    *own = NULL;
    if (c->mode != M_STEP)
        return c->mode != M_TERMINATED ? "doStep called before exitInitializationMode"
                                       : "doStep called after terminate";
    if (!(isfinite(h) && h > 0.0)) {
        char r[32];
        pmlm_repr(h, r);
        sprintf(buf, "communicationStepSize = %s s is not a finite value > 0", r);
        return buf;
    }
    if (!(fabs(t - c->t) <= TIME_TOLERANCE * fmax(1.0, fabs(c->t)))) {
        char a[32], b[32];
        pmlm_repr(t, a);
        pmlm_repr(c->t, b);
        sprintf(buf, "currentCommunicationPoint = %s s is not the FMU's current time %s s",
                a, b);
        return buf;
    }
    if (c->refused) {
        *own = c->refused;
        c->refused = NULL;
        return *own;
    }
    pending = c->init_error ? c->init_error : first_bad(c);
    if (pending)
        return pending;
    if (c->have_vals && c->out_error)
        return c->out_error;
    return NULL;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *c = comp;
    char buf[256], *own, a[32], b[32], *m;
    const char *refusal = step_refusal(c, t, h, buf, &own);
    pmlm_error err;
    int retry = 0;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (refusal) {
        int discard = refusal == c->out_error && c->out_retry;
        pmlm_repr(t, a);
        pmlm_repr(h, b);
        m = fault(c, "doStep(%s, %s) %s: %s", a, b, discard ? "discarded" : "refused",
                  refusal);
        free(m);
        free(own);
        return discard ? fmi2Discard : fmi2Error;
    }
    c->t = t;
    err.message[0] = 0;
    if (model_step(c, t, h, &err, &retry) != PMLM_OK) {
        pmlm_repr(t, a);
        pmlm_repr(h, b);
        if (retry)
            m = fault(c, "doStep(%s, %s) discarded: %s", a, b, err.message);
        else
            m = fault(c, "%s", err.message);
        free(m);
        return retry ? fmi2Discard : fmi2Error;
    }
    c->t = t + h;
    memset(c->has_der, 0, sizeof c->has_der);
    if (MODEL_TIME_DEPENDENT_OUTPUTS) {
        c->have_vals = 0;
        set_str(&c->out_error, NULL);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    (void)c;
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component c, fmi2StatusKind s)
{
    (void)c;
    (void)s;
    return fmi2Discard;
}

FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, fmi2StatusKind s, fmi2Status *v)
{
    (void)v;
    return no_status(c, s);
}

FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, fmi2StatusKind s, fmi2Real *v)
{
    Instance *i = c;
    if (s == fmi2LastSuccessfulTime) {
        *v = i->t;
        return fmi2OK;
    }
    return no_status(c, s);
}

FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, fmi2StatusKind s,
                                            fmi2Integer *v)
{
    (void)v;
    return no_status(c, s);
}

FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, fmi2StatusKind s,
                                            fmi2Boolean *v)
{
    (void)v;
    return no_status(c, s);
}

FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, fmi2StatusKind s, fmi2String *v)
{
    (void)v;
    return no_status(c, s);
}

/* ---- input and output derivatives (FMI 2.0 section 4.2.1) --------------------------- */

/* _derivative_refs: each vr a Real input (inputs) or output, of order 1..MODEL_MAX_ORDER
   (the order 1 only here); otherwise log why and return 0. */
static int derivative_refs(Instance *c, const char *call, const fmi2ValueReference vr[],
                           size_t n, const fmi2Integer order[], int inputs)
{
    size_t k;
    for (k = 0; k < n; k++) {
        int ok = vr[k] < N_VARIABLES && VARIABLES[vr[k]].type == T_REAL &&
                 VARIABLES[vr[k]].causality == (inputs ? C_INPUT : C_OUTPUT);
        if (!ok) {
            if (vr[k] < N_VARIABLES)
                free(fault(c, "%s: variable %s (value reference %u) is not a Real %s", call,
                           VARIABLES[vr[k]].name, vr[k], inputs ? "input" : "output"));
            else
                free(fault(c, "%s: no variable has value reference %u", call, vr[k]));
            return 0;
        }
        if (!(1 <= order[k] && order[k] <= (inputs ? 1 : MODEL_MAX_ORDER))) {
            free(fault(c, "%s: order %d of %s is not supported (this FMU provides order 1)",
                       call, order[k], VARIABLES[vr[k]].name));
            return 0;
        }
    }
    return 1;
}

FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp,
                                                   const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[],
                                                   const fmi2Real value[])
{
    static const char call[] = "fmi2SetRealInputDerivatives";
    Instance *c = comp;
    size_t k;
    if (!MODEL_CAN_INTERPOLATE) {
        free(fault(c, "%s: this FMU does not interpolate its inputs (canInterpolateInputs is "
                   "false)", call));
        return fmi2Error;
    }
    if (c->mode != M_INITIALIZATION && c->mode != M_STEP) {
        free(fault(c, "%s called %s", call, c->mode == M_TERMINATED ? "after terminate"
                                                                    : "before initialisation"));
        return fmi2Error;
    }
    if (!derivative_refs(c, call, vr, n, order, 1))
        return fmi2Error;
    for (k = 0; k < n; k++)
        if (!isfinite(value[k])) {
            char r[32];
            pmlm_repr(value[k], r);
            free(fault(c, "%s: the rate of input %s = %s is not a finite number", call,
                       VARIABLES[vr[k]].name, r));
            return fmi2Error;
        }
    for (k = 0; k < n; k++) {
        c->has_der[vr[k]] = value[k] != 0.0;
        c->der[vr[k]] = value[k];
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp,
                                                    const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[],
                                                    fmi2Real value[])
{
    static const char call[] = "fmi2GetRealOutputDerivatives";
    Instance *c = comp;
    double rates[N_OUTPUTS + 1];
    pmlm_error err;
    const void *po;
    size_t k;
    if (MODEL_MAX_ORDER < 1) {
        free(fault(c, "%s: this FMU provides no output derivatives (maxOutputDerivativeOrder "
                   "is 0)", call));
        return fmi2Error;
    }
    if (c->mode != M_STEP) {
        free(fault(c, "%s called %s", call, c->mode == M_TERMINATED
                                                ? "after terminate"
                                                : "before exitInitializationMode"));
        return fmi2Error;
    }
    if (!derivative_refs(c, call, vr, n, order, 0))
        return fmi2Error;
    if (c->have_vals && c->out_error) {
        free(fault(c, "%s: the outputs cannot be computed: %s", call, c->out_error));
        return fmi2Error;
    }
    err.message[0] = 0;
    po = params(c, &err);
    if (!po || model_output_rates(c, po, vr, n, rates, &err) != PMLM_OK) {
        free(fault(c, "%s: %s", call, err.message));
        return fmi2Error;
    }
    for (k = 0; k < n; k++) {
        double x = rates[out_slot(vr[k])];
        if (!isfinite(x)) {
            char r[32];
            pmlm_repr(x, r);
            free(fault(c, "%s: the rate of output %s = %s is not a finite number", call,
                       VARIABLES[vr[k]].name, r));
            return fmi2Error;
        }
        value[k] = x;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp,
                                                    const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz,
                                                    const fmi2Real du[], fmi2Real dz[])
{
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)du;
    (void)dz;
    free(fault(comp, "fmi2GetDirectionalDerivative: this FMU provides no directional "
               "derivatives (providesDirectionalDerivative is false)"));
    return fmi2Error;
}

/* ---- FMU state ---------------------------------------------------------------------- */

/* A state: the instance's values (strings copied), tagged with this build's GUID. The
   parameter object is not kept: it is rebuilt from the values when next needed. */
/* The address that marks a state of this build in this process. */
static const char STATE_TAG[] = MODEL_GUID;

typedef struct {
    const char *guid;   /* STATE_TAG of the build that made it */
    Instance copy;      /* name, logger and po unused */
} State;

static void copy_values(Instance *to, const Instance *from)
{
    int k;
    to->t = from->t;
    to->mode = from->mode;
    to->initialized = from->initialized;
    for (k = 0; k < N_VARIABLES; k++) {
        to->val[k].r = from->val[k].r;
        to->val[k].i = from->val[k].i;
        set_str(&to->val[k].s, from->val[k].s ? dup(from->val[k].s) : NULL);
    }
    for (k = 0; k < N_BAD; k++) {
        set_str(&to->bad[k], from->bad[k] ? dup(from->bad[k]) : NULL);
        to->bad_seq[k] = from->bad_seq[k];
    }
    to->seq = from->seq;
    set_str(&to->init_error, from->init_error ? dup(from->init_error) : NULL);
    set_str(&to->out_error, from->out_error ? dup(from->out_error) : NULL);
    to->out_retry = from->out_retry;
    to->have_vals = from->have_vals;
    memcpy(to->vals, from->vals, sizeof to->vals);
    memcpy(to->last, from->last, sizeof to->last);
    memcpy(to->known, from->known, sizeof to->known);
    memcpy(to->xs, from->xs, sizeof to->xs);
    to->has_h_next = from->has_h_next;
    memcpy(to->has_der, from->has_der, sizeof to->has_der);
    memcpy(to->der, from->der, sizeof to->der);
    to->flag = from->flag;
}

static void free_copy(Instance *c)
{
    int k;
    for (k = 0; k < N_VARIABLES; k++)
        free(c->val[k].s);
    for (k = 0; k < N_BAD; k++)
        free(c->bad[k]);
    free(c->init_error);
    free(c->out_error);
    free(c->refused);
}

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state)
{
    State *s = *state;
    if (!s || s->guid != STATE_TAG) {
        s = calloc(1, sizeof *s);
        if (!s)
            return fmi2Error;
        s->guid = STATE_TAG;
    }
    copy_values(&s->copy, comp);
    *state = s;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state)
{
    Instance *c = comp;
    const State *s = state;
    if (!s || s->guid != STATE_TAG) {
        REFUSE(c, "fmi2SetFMUstate refused, the state is unchanged: it is not an FMU state "
               "of this FMU");
        return fmi2OK;
    }
    copy_values(c, &s->copy);
    invalidate(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state)
{
    State *s = state ? *state : NULL;
    (void)comp;
    if (s) {
        free_copy(&s->copy);
        free(s);
        *state = NULL;
    }
    return fmi2OK;
}

/* Serialised: "PMLM" MODEL_GUID '\0', then the fields, strings length-prefixed. */
typedef struct {
    char *p;
    size_t n, cap;
    int ok;
} Buf;

static void put(Buf *b, const void *data, size_t n)
{
    if (b->p && b->n + n <= b->cap)
        memcpy(b->p + b->n, data, n);
    b->n += n;
}

static void put_str(Buf *b, const char *s)
{
    int len = s ? (int)strlen(s) : -1;
    put(b, &len, sizeof len);
    if (s)
        put(b, s, (size_t)len);
}

static void take(Buf *b, void *data, size_t n)
{
    if (b->n + n > b->cap) {
        b->ok = 0;
        memset(data, 0, n);
        return;
    }
    memcpy(data, b->p + b->n, n);
    b->n += n;
}

static char *take_str(Buf *b)
{
    int len;
    char *s;
    take(b, &len, sizeof len);
    if (!b->ok || len < 0 || (size_t)len > b->cap - b->n)
        return NULL;
    s = malloc((size_t)len + 1);
    if (s) {
        memcpy(s, b->p + b->n, (size_t)len);
        s[len] = 0;
    }
    b->n += (size_t)len;
    return s;
}

static void serialize(Buf *b, const Instance *c)
{
    int k, format = STATE_FORMAT;
    put(b, "PMLM", 4);
    put(b, MODEL_GUID, sizeof MODEL_GUID);
    put(b, &format, sizeof format);
    put(b, &c->t, sizeof c->t);
    put(b, &c->mode, sizeof c->mode);
    for (k = 0; k < N_VARIABLES; k++) {
        put(b, &c->val[k].r, sizeof(double));
        put(b, &c->val[k].i, sizeof(int));
        put_str(b, c->val[k].s);
    }
    for (k = 0; k < N_BAD; k++) {
        put_str(b, c->bad[k]);
        put(b, &c->bad_seq[k], sizeof c->bad_seq[k]);
    }
    put(b, &c->seq, sizeof c->seq);
    put_str(b, c->init_error);
    put(b, c->last, sizeof c->last);
    put(b, c->has_der, sizeof c->has_der);
    put(b, c->der, sizeof c->der);
    put(b, &c->flag, sizeof c->flag);
    put(b, c->xs, sizeof c->xs);
    put(b, &c->has_h_next, sizeof c->has_h_next);
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state,
                                                  size_t *size)
{
    Buf b = {NULL, 0, 0, 1};
    (void)comp;
    serialize(&b, &((State *)state)->copy);
    *size = b.n;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state,
                                             fmi2Byte data[], size_t size)
{
    Buf b = {data, 0, size, 1};
    (void)comp;
    serialize(&b, &((State *)state)->copy);
    return b.n <= size ? fmi2OK : fmi2Error;
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[],
                                               size_t size, fmi2FMUstate *state)
{
    Instance *c = comp;
    Buf b = {(char *)data, 0, size, 1};
    char head[4 + sizeof MODEL_GUID];
    int format, k;
    State *s;
    take(&b, head, sizeof head);
    if (!b.ok || memcmp(head, "PMLM", 4) || memcmp(head + 4, MODEL_GUID, sizeof MODEL_GUID)) {
        free(fault(c, "fmi2DeSerializeFMUstate: these %lu bytes are not a serialized state "
                   "of this FMU (%s %s)", (unsigned long)size, MODEL_NAME, MODEL_GUID));
        return fmi2Error;
    }
    take(&b, &format, sizeof format);
    if (format != STATE_FORMAT) {
        free(fault(c, "fmi2DeSerializeFMUstate: state format %d, this FMU reads %d", format,
                   STATE_FORMAT));
        return fmi2Error;
    }
    s = calloc(1, sizeof *s);
    if (!s)
        return fmi2Error;
    s->guid = STATE_TAG;
    take(&b, &s->copy.t, sizeof s->copy.t);
    take(&b, &s->copy.mode, sizeof s->copy.mode);
    for (k = 0; k < N_VARIABLES; k++) {
        take(&b, &s->copy.val[k].r, sizeof(double));
        take(&b, &s->copy.val[k].i, sizeof(int));
        s->copy.val[k].s = take_str(&b);
    }
    for (k = 0; k < N_BAD; k++) {
        s->copy.bad[k] = take_str(&b);
        take(&b, &s->copy.bad_seq[k], sizeof s->copy.bad_seq[k]);
    }
    take(&b, &s->copy.seq, sizeof s->copy.seq);
    s->copy.init_error = take_str(&b);
    take(&b, s->copy.last, sizeof s->copy.last);
    take(&b, s->copy.has_der, sizeof s->copy.has_der);
    take(&b, s->copy.der, sizeof s->copy.der);
    take(&b, &s->copy.flag, sizeof s->copy.flag);
    take(&b, s->copy.xs, sizeof s->copy.xs);
    take(&b, &s->copy.has_h_next, sizeof s->copy.has_h_next);
    if (!b.ok || b.n != size || s->copy.mode < M_INSTANTIATED || s->copy.mode > M_TERMINATED) {
        free_copy(&s->copy);
        free(s);
        free(fault(c, "fmi2DeSerializeFMUstate: these %lu bytes are not a serialized state "
                   "of this FMU (%s %s)", (unsigned long)size, MODEL_NAME, MODEL_GUID));
        return fmi2Error;
    }
    s->copy.initialized = (s->copy.mode == M_STEP || s->copy.mode == M_TERMINATED) &&
                          !s->copy.init_error;
    *state = s;
    return fmi2OK;
}
