/* The standard-free core of every compiled PMLM FMU (cosimulation.h): written once for
   FMI 2.0 and 3.0, co-simulation and Model Exchange.

   The rules and the message texts are those of the Python FMUs (fmu_src/model.py, the
   adapter of the instance's standard, fmu_src/fmi2.py or fmu_src/fmi3.py, and each
   model): every fault is logged as "<model> '<instance>' at t = <t> s: <what>" with
   status Error, category logStatusError; a refused value keeps the previous one and makes
   exitInitializationMode and doStep fail until corrected. In FMI 2.0 a refused call (a
   fixed parameter or an output set, an unknown value reference, a foreign FMU state)
   makes the next doStep fail too; in FMI 3.0 it is logged only. The model file supplies
   the parameter object and the outputs (model.h); the variables come from the generated
   config.h. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosimulation.h"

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

static void log_msg(const Instance *c, int status, const char *category, const char *msg)
{
    if (c->logger)
        c->logger(c, status, category, msg);
}

/* _error: log "<model> '<instance>' at t = <t> s: <what>" (Error); return a copy. */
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
    log_msg(c, S_ERROR, "logStatusError", msg);
    return msg;
}

/* _refuse: log a refused call; in FMI 2.0 the next doStep fails with it. */
static void refuse_call(Instance *c, char *msg)
{
    if (c->fmi == 3)
        free(msg);
    else
        set_str(&c->refused, msg);
}

#define REFUSE(c, ...) refuse_call((c), fault((c), __VA_ARGS__))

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
                c->vals[j] = c->me ? NAN : c->last[j];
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
            out[j] = c->me ? NAN : c->last[j];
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

/* FMI 3.0's _checked_outputs: every output at once, kept for the point only when all
   are computed and finite; PMLM_OK, or the reason in err (nothing logged). */
static pmlm_status outputs3(Instance *c, pmlm_error *err)
{
    double out[N_OUTPUTS + 1];
    const void *po;
    int j, k = 0;
    if (c->have_vals)
        return PMLM_OK;
    po = params(c, err);
    if (!po)
        return err->status;
    if (model_outputs(c, po, out, err) != PMLM_OK)
        return err->status;
    for (j = 0; j < N_VARIABLES; j++) {
        if (VARIABLES[j].causality != C_OUTPUT)
            continue;
        if (!isfinite(out[k])) {
            char r[32];
            pmlm_repr(out[k] == out[k] ? out[k] : NAN, r);
            return pmlm_fail(err, PMLM_PARAMETER_ERROR, "output %s = %s is not finite",
                             VARIABLES[j].name, r);
        }
        k++;
    }
    memcpy(c->vals, out, sizeof c->vals);
    memcpy(c->last, out, sizeof c->last);
    c->have_vals = 1;
    return PMLM_OK;
}

/* FMI 3.0's _outputs()[slot]: where the outputs cannot be computed, logged (at every
   call) and held (co-simulation) or NaN (Model Exchange). */
static double output3(Instance *c, int slot)
{
    pmlm_error err;
    err.status = PMLM_OK;
    err.message[0] = 0;
    if (outputs3(c, &err) == PMLM_OK)
        return c->vals[slot];
    free(fault(c, "%s", err.message));
    return c->me ? NAN : c->last[slot];
}

double pmlm_output(Instance *c, int slot)
{
    return c->fmi == 3 ? output3(c, slot) : output(c, slot);
}

pmlm_status pmlm_step_output(Instance *c, int slot, double *x, pmlm_error *err, int *retry)
{
    if (c->fmi == 3) {
        if (outputs3(c, err) != PMLM_OK) {
            *retry = model_shorter_step(err);
            return err->status;
        }
        *x = c->vals[slot];
        return PMLM_OK;
    }
    *x = output(c, slot);
    if (c->out_error) {
        *retry = c->out_retry;
        return pmlm_fail(err, PMLM_PARAMETER_ERROR, "the outputs cannot be computed: %s",
                         c->out_error);
    }
    return PMLM_OK;
}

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
        log_msg(c, S_WARNING, "logStatusWarning", msg);
}

double pmlm_rate(const Instance *c, int vr, double otherwise)
{
    return c->has_der[vr] ? c->der[vr] : otherwise;
}

/* The output slot of value reference vr, or -1. */
static int out_slot(unsigned int vr)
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

Instance *pmlm_instantiate(const char *name, int fmi, int logging_on, pmlm_log logger,
                           void *env, void (*callback)(void))
{
    Instance *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->name = dup(name);
    c->fmi = fmi;
    c->logging_on = logging_on != 0;
    c->warnings_listed = 1;
    c->logger = logger;
    c->env = env;
    c->callback = callback;
    reset_values(c);
    return c;
}

void pmlm_free_instance(Instance *c)
{
    int k;
    if (!c)
        return;
    reset_values(c);
    for (k = 0; k < N_VARIABLES; k++)
        free(c->val[k].s);
    free(c->name);
    free(c);
}

void pmlm_reset(Instance *c) { reset_values(c); }

/* Error messages always reach the logger; the others while logging is on for their
   category (all categories when none is named), as the Python FMUs' binary does. */
void pmlm_set_debug_logging(Instance *c, int on, size_t n, const char *const categories[])
{
    size_t k;
    c->logging_on = on != 0;
    c->warnings_listed = n == 0;
    for (k = 0; k < n; k++)
        if (categories && categories[k] && strcmp(categories[k], "logStatusWarning") == 0)
            c->warnings_listed = 1;
}

/* FMI 2.0 (setup_experiment): a non-finite start is a refused value (time 0); FMI 3.0:
   logged, the time stays. */
void pmlm_start_time(Instance *c, double start)
{
    char r[32], now[32];
    pmlm_repr(start, r);
    if (c->fmi == 3) {
        if (!isfinite(start)) {
            pmlm_repr(c->t, now);
            free(fault(c, "fmi3EnterInitializationMode(startTime = %s): not a finite time "
                       "(refused, the time stays %s s)", r, now));
            return;
        }
        c->t = start;
        c->have_vals = 0;
        return;
    }
    c->t = start;
    c->have_vals = 0;
    if (!isfinite(c->t)) {
        mark_bad(c, N_VARIABLES, fault(c, "startTime = %s is not finite", r));
        c->t = 0.0;
    }
}

/* FMI 3.0: initialised again only by a successful exitInitializationMode. */
int pmlm_enter_initialization(Instance *c)
{
    if (c->fmi == 3)
        set_mode(c, M_INITIALIZATION);
    else if (c->mode == M_INSTANTIATED)
        set_mode(c, M_INITIALIZATION);
    return S_OK;
}

int pmlm_exit_initialization(Instance *c)
{
    pmlm_error err;
    const char *bad;
    set_str(&c->init_error, NULL);
    c->have_vals = 0;
    invalidate(c);
    err.message[0] = 0;
    if (c->fmi == 3) {  /* fmi3.py: refused while a value is refused; nothing is kept */
        bad = first_bad(c);
        if (bad) {
            free(fault(c, "exitInitializationMode refused: %s", bad));
            return S_ERROR;
        }
        if (!params(c, &err) || model_initialize(c, c->po, &err) != PMLM_OK) {
            free(fault(c, "%s", err.message));
            return S_ERROR;
        }
        set_mode(c, M_STEP);
        return S_OK;
    }
    if (!params(c, &err) || model_initialize(c, c->po, &err) != PMLM_OK)
        c->init_error = fault(c, "%s", err.message);
    set_mode(c, M_STEP);
    return c->init_error || first_bad(c) ? S_ERROR : S_OK;
}

/* FMI 3.0 (pythonfmu3's terminate): nothing changes. */
int pmlm_terminate(Instance *c)
{
    if (c->fmi != 3)
        set_mode(c, M_TERMINATED);
    return S_OK;
}

/* ---- get / set ---------------------------------------------------------------------- */

/* The type family of a variable in the instance's standard (an Enumeration is an Integer
   in FMI 2.0, an Int64 in FMI 3.0). */
static int family(const Instance *c, const pmlm_var *v)
{
    return c->fmi == 3 && v->enumeration ? T_ENUM : v->type;
}

/* _unknown: a reference that is not a variable of this type. */
static void unknown(Instance *c, const char *call, unsigned int vr, int type)
{
    static const char *const KIND3[] = {"float64", "int32", "boolean", "string", "int64"};
    static const char *const NAME3[] = {"Float64", "Int32", "Boolean", "String", "Int64"};
    if (c->fmi == 3 && vr < N_VARIABLES)
        REFUSE(c, "fmi3%s%s: variable %s (value reference %u) is not %s", call, NAME3[type],
               VARIABLES[vr].name, vr, KIND3[type]);
    else if (c->fmi == 3)
        REFUSE(c, "fmi3%s%s: no variable has value reference %u", call, NAME3[type], vr);
    else if (vr < N_VARIABLES)
        REFUSE(c, "fmi2%s%s: variable %s (value reference %u) is %s, not %s", call,
               TYPE_NAMES[type], VARIABLES[vr].name, vr, TYPE_NAMES[VARIABLES[vr].type],
               TYPE_NAMES[type]);
    else
        REFUSE(c, "fmi2%s%s: no variable has value reference %u", call, TYPE_NAMES[type], vr);
}

void pmlm_get(Instance *c, int type, unsigned int vr, pmlm_value *out)
{
    memset(out, 0, sizeof *out);
    if (c->fmi == 3 && type == T_REAL && vr == N_VARIABLES) {  /* FMI 3.0's time */
        out->r = c->t;
    } else if (vr >= N_VARIABLES || family(c, &VARIABLES[vr]) != type) {
        unknown(c, "Get", vr, type);
        out->s = "";
    } else if (VARIABLES[vr].causality == C_OUTPUT) {
        out->r = pmlm_output(c, out_slot(vr));
    } else
        *out = c->val[vr];
}

/* _value_setter and the output setter. */
void pmlm_set(Instance *c, int type, unsigned int vr, pmlm_value value)
{
    const pmlm_var *v;
    char r[MSG / 2], now[MSG / 2];
    const char *kind;
    double x;
    if (vr >= N_VARIABLES || family(c, &VARIABLES[vr]) != type) {
        unknown(c, "Set", vr, type);
        return;
    }
    v = &VARIABLES[vr];
    type = v->type;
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
    if (c->fmi == 3)  /* fmi3.py: the refused values only */
        return first_bad(c);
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

int pmlm_do_step(Instance *c, double t, double h)
{
    char buf[256], *own, a[32], b[32];
    const char *refusal = step_refusal(c, t, h, buf, &own);
    pmlm_error err;
    int retry = 0;
    pmlm_repr(t, a);
    pmlm_repr(h, b);
    if (refusal) {
        int discard = refusal == c->out_error && c->out_retry;
        free(fault(c, "doStep(%s, %s) %s: %s", a, b, discard ? "discarded" : "refused",
                   refusal));
        free(own);
        return discard ? S_DISCARD : S_ERROR;
    }
    c->t = t;
    err.message[0] = 0;
    if (model_step(c, t, h, &err, &retry) != PMLM_OK) {
        if (retry)
            free(fault(c, "doStep(%s, %s) discarded: %s", a, b, err.message));
        else if (c->fmi == 3)
            free(fault(c, "doStep(%s, %s) refused: %s", a, b, err.message));
        else
            free(fault(c, "%s", err.message));
        return retry ? S_DISCARD : S_ERROR;
    }
    c->t = t + h;
    memset(c->has_der, 0, sizeof c->has_der);
    if (MODEL_TIME_DEPENDENT_OUTPUTS || c->fmi == 3) {
        c->have_vals = 0;
        set_str(&c->out_error, NULL);
    }
    return S_OK;
}

int pmlm_unsupported(Instance *c, const char *what)
{
    free(fault(c, "%s", what));
    return S_ERROR;
}

/* ---- input and output derivatives (FMI 2.0 section 4.2.1) --------------------------- */

/* _derivative_refs: each vr a Real input (inputs) or output, of order 1..MODEL_MAX_ORDER
   (the order 1 only here); otherwise log why and return 0. */
static int derivative_refs(Instance *c, const char *call, const unsigned int vr[],
                           size_t n, const int order[], int inputs)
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

int pmlm_set_input_derivatives(Instance *c, const char *call, const unsigned int vr[],
                               size_t n, const int order[], const double value[])
{
    size_t k;
    if (!MODEL_CAN_INTERPOLATE) {
        free(fault(c, "%s: this FMU does not interpolate its inputs (canInterpolateInputs is "
                   "false)", call));
        return S_ERROR;
    }
    if (c->mode != M_INITIALIZATION && c->mode != M_STEP) {
        free(fault(c, "%s called %s", call, c->mode == M_TERMINATED ? "after terminate"
                                                                    : "before initialisation"));
        return S_ERROR;
    }
    if (!derivative_refs(c, call, vr, n, order, 1))
        return S_ERROR;
    for (k = 0; k < n; k++)
        if (!isfinite(value[k])) {
            char r[32];
            pmlm_repr(value[k], r);
            free(fault(c, "%s: the rate of input %s = %s is not a finite number", call,
                       VARIABLES[vr[k]].name, r));
            return S_ERROR;
        }
    for (k = 0; k < n; k++) {
        c->has_der[vr[k]] = value[k] != 0.0;
        c->der[vr[k]] = value[k];
    }
    return S_OK;
}

int pmlm_get_output_derivatives(Instance *c, const char *call, const unsigned int vr[],
                                size_t n, const int order[], double value[])
{
    double rates[N_OUTPUTS + 1];
    pmlm_error err;
    const void *po;
    size_t k;
    if (MODEL_MAX_ORDER < 1) {
        free(fault(c, "%s: this FMU provides no output derivatives (maxOutputDerivativeOrder "
                   "is 0)", call));
        return S_ERROR;
    }
    if (c->mode != M_STEP) {
        free(fault(c, "%s called %s", call, c->mode == M_TERMINATED
                                                ? "after terminate"
                                                : "before exitInitializationMode"));
        return S_ERROR;
    }
    if (!derivative_refs(c, call, vr, n, order, 0))
        return S_ERROR;
    if (c->have_vals && c->out_error) {
        free(fault(c, "%s: the outputs cannot be computed: %s", call, c->out_error));
        return S_ERROR;
    }
    err.message[0] = 0;
    po = params(c, &err);
    if (!po || model_output_rates(c, po, vr, n, rates, &err) != PMLM_OK) {
        free(fault(c, "%s: %s", call, err.message));
        return S_ERROR;
    }
    for (k = 0; k < n; k++) {
        double x = rates[out_slot(vr[k])];
        if (!isfinite(x)) {
            char r[32];
            pmlm_repr(x, r);
            free(fault(c, "%s: the rate of output %s = %s is not a finite number", call,
                       VARIABLES[vr[k]].name, r));
            return S_ERROR;
        }
        value[k] = x;
    }
    return S_OK;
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

int pmlm_get_state(Instance *comp, void **state)
{
    State *s = *state;
    if (!s || s->guid != STATE_TAG) {
        s = calloc(1, sizeof *s);
        if (!s)
            return S_ERROR;
        s->guid = STATE_TAG;
    }
    copy_values(&s->copy, comp);
    *state = s;
    return S_OK;
}

int pmlm_set_state(Instance *c, const char *call, const void *state)
{
    const State *s = state;
    double last[N_OUTPUTS + 1];
    if (!s || s->guid != STATE_TAG) {
        REFUSE(c, "%s refused, the state is unchanged: it is not an FMU state of this FMU",
               call);
        return S_OK;
    }
    memcpy(last, c->last, sizeof last);
    copy_values(c, &s->copy);
    if (c->fmi == 3) {  /* fmi3.py keeps no outputs in a state */
        memcpy(c->last, last, sizeof last);
        c->have_vals = 0;
    }
    invalidate(c);
    return S_OK;
}

void pmlm_free_state(void **state)
{
    State *s = state ? *state : NULL;
    if (s) {
        free_copy(&s->copy);
        free(s);
        *state = NULL;
    }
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

size_t pmlm_state_size(const void *state)
{
    Buf b = {NULL, 0, 0, 1};
    serialize(&b, &((const State *)state)->copy);
    return b.n;
}

int pmlm_serialize_state(const void *state, char *data, size_t size)
{
    Buf b = {data, 0, size, 1};
    serialize(&b, &((const State *)state)->copy);
    return b.n <= size ? S_OK : S_ERROR;
}

int pmlm_deserialize_state(Instance *c, const char *call, const char *data, size_t size,
                           void **state)
{
    Buf b = {(char *)data, 0, size, 1};
    char head[4 + sizeof MODEL_GUID];
    int format, k;
    State *s;
    take(&b, head, sizeof head);
    if (!b.ok || memcmp(head, "PMLM", 4) || memcmp(head + 4, MODEL_GUID, sizeof MODEL_GUID)) {
        free(fault(c, "%s: these %lu bytes are not a serialized state "
                   "of this FMU (%s %s)", call, (unsigned long)size, MODEL_NAME, MODEL_GUID));
        return S_ERROR;
    }
    take(&b, &format, sizeof format);
    if (format != STATE_FORMAT) {
        free(fault(c, "%s: state format %d, this FMU reads %d", call, format,
                   STATE_FORMAT));
        return S_ERROR;
    }
    s = calloc(1, sizeof *s);
    if (!s)
        return S_ERROR;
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
        free(fault(c, "%s: these %lu bytes are not a serialized state "
                   "of this FMU (%s %s)", call, (unsigned long)size, MODEL_NAME, MODEL_GUID));
        return S_ERROR;
    }
    s->copy.initialized = (s->copy.mode == M_STEP || s->copy.mode == M_TERMINATED) &&
                          !s->copy.init_error;
    *state = s;
    return S_OK;
}

/* ---- Model Exchange: model.py's continuous-time calls, the same in FMI 2.0 and 3.0 ---- */

/* Python's repr of a list of floats, in out (size bytes). */
static void list_repr(const double x[], size_t n, char *out, size_t size)
{
    size_t k, len = 0;
    char r[32];
    out[len++] = '[';
    for (k = 0; k < n && len + 40 < size; k++) {
        pmlm_repr(x[k], r);
        len += (size_t)snprintf(out + len, size - len, "%s%s", k ? ", " : "", r);
    }
    snprintf(out + len, size - len, "]");
}

/* set_time: a non-finite time is refused (logged); the call passes. */
int pmlm_set_time(Instance *c, double t)
{
    if (!isfinite(t)) {
        char r[32];
        pmlm_repr(t, r);
        free(fault(c, "setTime(%s) refused: not a finite time", r));
        return S_OK;
    }
    if (t != c->t) {
        c->t = t;
        c->have_vals = 0;
    }
    return S_OK;
}

int pmlm_get_continuous_states(Instance *c, double x[], size_t n)
{
    double v[N_STATES + 1];
    int k;
    model_states(c, v);
    for (k = 0; (size_t)k < n && k < N_STATES; k++)
        x[k] = v[k];
    return S_OK;
}

/* set_continuous_states: a wrong count or a non-finite value is refused (logged). */
int pmlm_set_continuous_states(Instance *c, const double x[], size_t n)
{
    size_t k;
    int ok = n == (size_t)N_STATES;
    for (k = 0; k < n; k++)
        ok &= isfinite(x[k]) != 0;
    if (!ok) {
        char r[MSG / 2];
        list_repr(x, n, r, sizeof r);
        free(fault(c, "setContinuousStates(%s) refused: %d finite values expected", r,
                   N_STATES));
        return S_OK;
    }
    model_set_states(c, x);
    c->have_vals = 0;
    return S_OK;
}

/* get_continuous_state_derivatives: fails (logged) where they cannot be computed. */
int pmlm_get_derivatives(Instance *c, double dx[], size_t n)
{
    double d[N_STATES + 1];
    pmlm_error err;
    const void *po;
    size_t k;
    int finite = 1;
    if (N_STATES == 0)
        return S_OK;
    err.status = PMLM_OK;
    err.message[0] = 0;
    po = params(c, &err);
    if (!po || model_derivatives(c, po, d, &err) != PMLM_OK) {
        free(fault(c, "%s", err.message));
        return S_ERROR;
    }
    for (k = 0; (int)k < N_STATES; k++)
        finite &= isfinite(d[k]) != 0;
    if (!finite) {
        char r[MSG / 2];
        list_repr(d, N_STATES, r, sizeof r);
        free(fault(c, "the state derivatives %s are not finite", r));
        return S_ERROR;
    }
    for (k = 0; k < n && (int)k < N_STATES; k++)
        dx[k] = d[k];
    return S_OK;
}

int pmlm_get_nominals(Instance *c, double x[], size_t n)
{
    size_t k;
    (void)c;
    for (k = 0; k < n; k++)
        x[k] = (int)k < N_STATES ? NOMINALS[k] : 1.0;
    return S_OK;
}

/* update_discrete_states: nothing jumps; the next time event, if any (once initialised). */
int pmlm_update_discrete_states(Instance *c, int *next_defined, double *next)
{
    pmlm_error err;
    const void *po;
    *next_defined = 0;
    *next = 0.0;
    if (!c->initialized)
        return S_OK;
    err.status = PMLM_OK;
    err.message[0] = 0;
    po = params(c, &err);
    if (!po) {
        free(fault(c, "%s", err.message));
        return S_ERROR;
    }
    *next_defined = model_next_event(c, po, c->t, next);
    return S_OK;
}

/* next_breakpoint: the first of points[0..n) after t (beyond a relative 1e-12); 0: none. */
int pmlm_next_breakpoint(const double *points, int n, double t, double *next)
{
    int k, found = 0;
    double after = t + 1e-12 * fmax(1.0, fabs(t));
    for (k = 0; k < n; k++)
        if (points[k] > after && (!found || points[k] < *next)) {
            *next = points[k];
            found = 1;
        }
    return found;
}
