/*
 * pmlm_fmi2: the FMI 2.0 entry points of the PMLM FMUs' binary (pmlm_model/fmus/native),
 * co-simulation and Model Exchange, over the Python host of pmlm_host.c.
 *
 * It runs a pythonfmu ``Fmi2Slave`` subclass (the adapter's Fmi2Instance): the slave
 * class's ``FMI_INTERFACES`` (absent: ("CoSimulation",)) says which fmi2Type
 * fmi2Instantiate accepts. Besides what the host does (pmlm_host.c's header):
 *
 * - fmuResourceLocation may be any form FMI 2.0 allows: file:///p, file:/p,
 *   file://localhost/p, percent-encoded UTF-8. The logger takes a printf format: each
 *   '%' of a message is doubled.
 * - fmi2SetRealInputDerivatives / fmi2GetRealOutputDerivatives call the slave's
 *   set_real_input_derivatives(vrs, orders, values) / get_real_output_derivatives(vrs,
 *   orders) when its class has them (else fmi2Error, not supported by this FMU).
 * - Model Exchange: the slave's pythonfmu3 ModelExchange methods (set_time,
 *   get_continuous_states, ..., update_discrete_states -> fmi2EventInfo).
 *
 * Build: python -m pmlm_model.fmus.native.build_wrapper (zig cc, glibc 2.17 baseline).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pmlm_host.h"

/* ---- FMI 2.0 types: the standard's header (fmpy/c-code), whose prototypes every
   entry point below must match ------------------------------------------------------ */

#include "fmi2Functions.h"

/* the host's statuses and kinds are FMI 2.0's */
typedef char same_numbers[(H_ERROR == (int)fmi2Error && H_FATAL == (int)fmi2Fatal &&
                           KIND_ME == (int)fmi2ModelExchange &&
                           KIND_CS == (int)fmi2CoSimulation) ? 1 : -1];

/* ---- the instance ------------------------------------------------------------------ */

typedef struct {
    Host h; /* first: a Comp * is a Host * */
    fmi2CallbackFunctions cb;
    double last_successful_time;
    int terminated;
} Comp;

/* FMI 2.0's logger takes a printf format: pass the message with each '%' doubled. */
static void log_to(const fmi2CallbackFunctions *cb, const char *instance, int status,
                   const char *category, const char *message) {
    if (!cb || !cb->logger) return;
    const char *m = message ? message : "";
    if (!strchr(m, '%')) {
        cb->logger(cb->componentEnvironment, instance, (fmi2Status)status, category, m);
        return;
    }
    size_t n = strlen(m);
    char *esc = (char *)malloc(2 * n + 1);
    if (!esc) return;
    size_t j = 0;
    for (size_t i = 0; i < n; ++i) {
        esc[j++] = m[i];
        if (m[i] == '%') esc[j++] = '%';
    }
    esc[j] = 0;
    cb->logger(cb->componentEnvironment, instance, (fmi2Status)status, category, esc);
    free(esc);
}

static void comp_log(const Host *h, int status, const char *category, const char *message) {
    const Comp *c = (const Comp *)h;
    log_to(&c->cb, h->name, status, category, message);
}

#define COMP(x) Comp *c = (Comp *)(x); if (!c) return fmi2Error
#define HOST(x) COMP(x); Host *h = &c->h
/* for the Model Exchange / co-simulation functions: refused on the other kind */
#define ME(x, fn) HOST(x); if (host_require_kind(h, KIND_ME, fn)) return fmi2Error
#define CS(x, fn) HOST(x); if (host_require_kind(h, KIND_CS, fn)) return fmi2Error

/* ---- FMI 2.0 functions ---------------------------------------------------------------- */

/* the functions FMI 2.0 and 3.0 share: FreeInstance, SetDebugLogging, ExitInitializationMode,
 * Terminate, the six FMU-state functions, and the Model Exchange state functions */
#define FMI(name) fmi2##name
#define Status fmi2Status
#define Instance fmi2Component
#define Boolean fmi2Boolean
#define Real fmi2Real
#define String fmi2String
#define FMUState fmi2FMUstate
#define Byte fmi2Byte
#define GET_STATE fmi2GetFMUstate
#define SET_STATE fmi2SetFMUstate
#define FREE_STATE fmi2FreeFMUstate
#define STATE_SIZE fmi2SerializedFMUstateSize
#define SERIALIZE_STATE fmi2SerializeFMUstate
#define DESERIALIZE_STATE fmi2DeSerializeFMUstate
#define GET_DERIVATIVES fmi2GetDerivatives
#include "pmlm_entries.h"

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuGUID;
    Comp *c = (Comp *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->h.log = comp_log;
    c->h.kind = fmuType == fmi2ModelExchange ? KIND_ME : KIND_CS;
    if (functions) c->cb = *functions;
    c->last_successful_time = NAN;
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        log_to(functions, instanceName ? instanceName : "", fmi2Error, "logStatusError",
               "fmi2Instantiate: fmuType is neither fmi2ModelExchange nor fmi2CoSimulation");
        free(c);
        return NULL;
    }
    if (!host_instantiate(&c->h, instanceName, "Fmi2Instance", fmuResourceLocation,
                          "fmuResourceLocation", visible, loggingOn)) {
        host_free(&c->h);
        free(c);
        return NULL;
    }
    return c;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    HOST(comp);
    return (fmi2Status)host_experiment(h, toleranceDefined, tolerance, startTime,
                                       stopTimeDefined, stopTime);
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    HOST(comp);
    return (fmi2Status)host_enter(h);
}

EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    HOST(comp);
    c->last_successful_time = NAN;
    c->terminated = 0;
    return (fmi2Status)host_reset(h);
}

/* ---- values --------------------------------------------------------------------------- */

EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                              fmi2Real value[]) {
    HOST(comp);
    return (fmi2Status)host_get_float(h, M_GET_REAL, "[getReal] PyObject_CallMethod", vr, nvr,
                                      value, nvr);
}

EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[]) {
    HOST(comp);
    return (fmi2Status)host_set_float(h, M_SET_REAL, "[setReal] PyObject_CallMethod", vr, nvr,
                                      value, nvr);
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[],
                                 size_t nvr, fmi2Integer value[]) {
    HOST(comp);
    return (fmi2Status)host_get_values(h, "get_integer", "[getInteger] PyObject_CallMethod",
                                       vr, nvr, value, nvr, sizeof *value);
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[],
                                 size_t nvr, fmi2Boolean value[]) {
    HOST(comp);
    return (fmi2Status)host_get_values(h, "get_boolean", "[getBoolean] PyObject_CallMethod",
                                       vr, nvr, value, nvr, sizeof *value);
}

EXPORT fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[],
                                size_t nvr, fmi2String value[]) {
    HOST(comp);
    return (fmi2Status)host_get_strings(h, vr, nvr, value, nvr);
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[],
                                 size_t nvr, const fmi2Integer value[]) {
    HOST(comp);
    return (fmi2Status)host_set_values(h, "set_integer", "[setInteger] PyObject_CallMethod",
                                       vr, nvr, value, nvr, sizeof *value);
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[],
                                 size_t nvr, const fmi2Boolean value[]) {
    HOST(comp);
    return (fmi2Status)host_set_values(h, "set_boolean", "[setBoolean] PyObject_CallMethod",
                                       vr, nvr, value, nvr, sizeof *value);
}

EXPORT fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[],
                                size_t nvr, const fmi2String value[]) {
    HOST(comp);
    return (fmi2Status)host_set_strings(h, vr, nvr, value, nvr);
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[],
                                               size_t nu, const fmi2ValueReference z[],
                                               size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    HOST(comp);
    return (fmi2Status)host_unsupported(h, "fmi2GetDirectionalDerivative");
}

/* ---- co-simulation ---------------------------------------------------------------------- */

/* slave.set_real_input_derivatives(vrs, orders, values): the order-th time derivative of
 * each input over the next step (canInterpolateInputs). */
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                              size_t nvr, const fmi2Integer order[],
                                              const fmi2Real value[]) {
    CS(comp, "fmi2SetRealInputDerivatives");
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *fn = host_optional_method(h, M_SET_REAL_DER, "fmi2SetRealInputDerivatives");
    PyObject *r = NULL;
    if (fn)
        r = host_invoke(h, fn, "[setRealInputDerivatives] PyObject_CallMethod",
                        host_tuple(3, host_vr_list(vr, nvr), host_int_list(order, nvr),
                                   host_float_list(value, nvr)));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi2OK : fmi2Error;
}

/* slave.get_real_output_derivatives(vrs, orders) -> the order-th time derivative of each
 * output at the current point (maxOutputDerivativeOrder). */
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                               size_t nvr, const fmi2Integer order[],
                                               fmi2Real value[]) {
    CS(comp, "fmi2GetRealOutputDerivatives");
    return (fmi2Status)host_output_derivatives(h, M_GET_REAL_DER, "fmi2GetRealOutputDerivatives",
                                               vr, nvr, order, value, nvr);
}

/* slave.do_step(t, h): False is fmi2Discard with fmi2Terminated true */
EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CS(comp, "fmi2DoStep");
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = host_slave_call(h, M_DO_STEP, "[doStep] PyObject_CallMethod",
                                  host_tuple(2, P.PyFloat_FromDouble(currentCommunicationPoint),
                                             P.PyFloat_FromDouble(communicationStepSize)));
    fmi2Status s = fmi2Error;
    if (r) {
        if (P.PyObject_IsTrue(r) > 0) {
            c->last_successful_time = currentCommunicationPoint + communicationStepSize;
            s = fmi2OK;
        } else {
            c->last_successful_time = currentCommunicationPoint;
            c->terminated = 1;
            s = fmi2Discard;
        }
        P.Py_DecRef(r);
    }
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component comp) {
    HOST(comp);
    return (fmi2Status)host_unsupported(h, "fmi2CancelStep");
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    HOST(comp);
    return (fmi2Status)host_unsupported(h, "fmi2GetStatus");
}

/* The other status kinds: fmi2Discard after a message (FMI 2.0: not available). */
static fmi2Status no_status(Host *h, const char *fn) {
    return (fmi2Status)host_refuse(h, H_DISCARD, fn);
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s,
                                    fmi2Real *value) {
    HOST(comp);
    if (s == fmi2LastSuccessfulTime && value) {
        *value = c->last_successful_time;
        return fmi2OK;
    }
    return no_status(h, "fmi2GetRealStatus (other than fmi2LastSuccessfulTime)");
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s,
                                       fmi2Integer *value) {
    (void)s; (void)value;
    HOST(comp);
    return no_status(h, "fmi2GetIntegerStatus");
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    HOST(comp);
    if (s == fmi2Terminated && value) {
        *value = c->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return no_status(h, "fmi2GetBooleanStatus (other than fmi2Terminated)");
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s,
                                      fmi2String *value) {
    (void)s; (void)value;
    HOST(comp);
    return no_status(h, "fmi2GetStringStatus");
}

/* ---- Model Exchange --------------------------------------------------------------------- */

/* slave.update_discrete_states() -> fmi2EventInfo */
EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    ME(comp, "fmi2NewDiscreteStates");
    int f[5];
    double next;
    int s = host_update(h, f, &next);
    if (info) {
        info->newDiscreteStatesNeeded = f[0];
        info->terminateSimulation = f[1];
        info->nominalsOfContinuousStatesChanged = f[2];
        info->valuesOfContinuousStatesChanged = f[3];
        info->nextEventTimeDefined = f[4];
        info->nextEventTime = next;
    }
    return (fmi2Status)s;
}

EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp,
                                              fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                              fmi2Boolean *enterEventMode,
                                              fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ME(comp, "fmi2CompletedIntegratorStep");
    return (fmi2Status)host_completed_step(h, enterEventMode, terminateSimulation);
}

