/*
 * pmlm_fmi3: the FMI 3.0 entry points of the PMLM FMI 3.0 FMUs' binary
 * (pmlm_model/fmus/native), Model Exchange and co-simulation, over the Python host of
 * pmlm_host.c.
 *
 * It runs a pythonfmu3 0.3.4 ``Fmi3SlaveBase`` subclass (the adapter's Fmi3Instance) with
 * the method names and arguments of pythonfmu3's own C++ wrapper (get_float64(vrs),
 * set_float64(vrs, values), do_step(t, h), get_continuous_state_derivatives(),
 * update_discrete_states(), _get_fmu_state(), ...), which it replaces on x86_64-linux.
 * Besides what the host does (pmlm_host.c's header):
 *
 * - resourcePath may be an absolute path (FMI 3.0) or a file: URI (file:///p, file:/p,
 *   file://localhost/p, percent-encoded UTF-8); logMessage takes the text as it is.
 * - fmi3EnterInitializationMode passes startTime to the slave (setup_experiment(startTime),
 *   then enter_initialization_mode()).
 * - A function the slave cannot serve (Float32, Int8 ... UInt32, Binary, Clock values,
 *   clocks, directional and adjoint derivatives, configuration mode, scheduled execution,
 *   variable dependencies; fmi3GetOutputDerivatives without get_output_derivatives) is
 *   fmi3Error with the logged message "FMI function not supported by this FMU: ...".
 *
 * Build: python -m pmlm_model.fmus.native.build_wrapper --wrapper fmi3 (zig cc, glibc 2.17).
 */
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>

#include "pmlm_host.h"

/* ---- FMI 3.0 types: the standard's header (fmpy/c-code), whose prototypes every
   entry point below must match ------------------------------------------------------ */

#include "fmi3Functions.h"

/* the host's statuses are FMI 3.0's */
typedef char same_numbers[(H_ERROR == (int)fmi3Error && H_FATAL == (int)fmi3Fatal) ? 1 : -1];

/* ---- the instance ------------------------------------------------------------------ */

typedef struct {
    Host h; /* first: a Comp * is a Host * */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Comp;

/* FMI 3.0's logMessage takes the message as it is (no printf format, no instance name). */
static void comp_log(const Host *h, int status, const char *category, const char *message) {
    const Comp *c = (const Comp *)h;
    if (c->log) c->log(c->env, (fmi3Status)status, category ? category : "",
                       message ? message : "");
}

#define HOST(x) Comp *c = (Comp *)(x); if (!c) return fmi3Error; Host *h = &c->h
/* a co-simulation function: refused on a Model Exchange instance (as in pmlm_fmi2.c) */
#define CS(x, fn) HOST(x); if (host_require_kind(h, KIND_CS, fn)) return fmi3Error
#define ME(x, fn) HOST(x); if (host_require_kind(h, KIND_ME, fn)) return fmi3Error

/* The logged fmi3Error of an FMI function this FMU does not serve. */
static fmi3Status unsupported(fmi3Instance instance, const char *fn) {
    HOST(instance);
    return (fmi3Status)host_unsupported(h, fn);
}

static void set_bool(fmi3Boolean *p, int v) {
    if (p) *p = v != 0;
}

/* the functions FMI 2.0 and 3.0 share: FreeInstance, SetDebugLogging, ExitInitializationMode,
 * Terminate, the six FMU-state functions, and the Model Exchange state functions */
#define FMI(name) fmi3##name
#define Status fmi3Status
#define Instance fmi3Instance
#define Boolean fmi3Boolean
#define Real fmi3Float64
#define String fmi3String
#define FMUState fmi3FMUState
#define Byte fmi3Byte
#define GET_STATE fmi3GetFMUState
#define SET_STATE fmi3SetFMUState
#define FREE_STATE fmi3FreeFMUState
#define STATE_SIZE fmi3SerializedFMUStateSize
#define SERIALIZE_STATE fmi3SerializeFMUState
#define DESERIALIZE_STATE fmi3DeserializeFMUState
#define GET_DERIVATIVES fmi3GetContinuousStateDerivatives
#include "pmlm_entries.h"

/* ---- instances, modes ------------------------------------------------------------------ */

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

static fmi3Instance instantiate(int kind, fmi3String instanceName, fmi3String resourcePath,
                                fmi3Boolean visible, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    Comp *c = (Comp *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->h.log = comp_log;
    c->h.kind = kind;
    c->env = env;
    c->log = logMessage;
    if (!host_instantiate(&c->h, instanceName, "Fmi3Instance", resourcePath, "resourcePath",
                          visible, loggingOn)) {
        host_free(&c->h);
        free(c);
        return NULL;
    }
    return c;
}

/* A refused instantiation: the message, NULL. */
static fmi3Instance refuse(fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
                           const char *why) {
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", why);
    return NULL;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                                 fmi3String instantiationToken,
                                                 fmi3String resourcePath, fmi3Boolean visible,
                                                 fmi3Boolean loggingOn,
                                                 fmi3InstanceEnvironment instanceEnvironment,
                                                 fmi3LogMessageCallback logMessage) {
    (void)instantiationToken;
    return instantiate(KIND_ME, instanceName, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)instantiationToken; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed)
        return refuse(instanceEnvironment, logMessage, "eventModeUsed = true: this FMU has no "
                      "event mode in co-simulation (hasEventMode is false)");
    return instantiate(KIND_CS, instanceName, resourcePath, visible, loggingOn,
                       instanceEnvironment, logMessage);
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return refuse(instanceEnvironment, logMessage, "FMI function not supported by this FMU: "
                  "fmi3InstantiateScheduledExecution (Model Exchange and co-simulation only)");
}

/* slave.setup_experiment(startTime), then slave.enter_initialization_mode() */
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                              fmi3Float64 tolerance, fmi3Float64 startTime,
                                              fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    HOST(instance);
    int s = host_experiment(h, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    return (fmi3Status)(s == H_OK ? host_enter(h) : s);
}

EXPORT fmi3Status fmi3Reset(fmi3Instance instance) {
    HOST(instance);
    return (fmi3Status)host_reset(h);
}

EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterConfigurationMode (the FMU has no structural parameter)");
}

EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3ExitConfigurationMode (the FMU has no structural parameter)");
}

EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CS(instance, "fmi3EnterStepMode");
    return fmi3OK;
}

/* ---- values ------------------------------------------------------------------------ */

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                 size_t nvr, fmi3Float64 values[], size_t nValues) {
    HOST(instance);
    return (fmi3Status)host_get_float(h, M_GET_F64, "[getFloat64] PyObject_CallMethod", vr,
                                      nvr, values, nValues);
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[],
                                 size_t nvr, const fmi3Float64 values[], size_t nValues) {
    HOST(instance);
    return (fmi3Status)host_set_float(h, M_SET_F64, "[setFloat64] PyObject_CallMethod", vr,
                                      nvr, values, nValues);
}

/* adapter get_NAME(vr bytes) -> bytes, set_NAME(vr bytes, value bytes) */
#define GETSET(Type, ctype, name)                                                          \
    EXPORT fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[],  \
                                    size_t nvr, ctype values[], size_t nValues) {          \
        HOST(instance);                                                                    \
        return (fmi3Status)host_get_values(h, "get_" name, "[get" #Type "] PyObject_CallMethod", \
                                           vr, nvr, values, nValues, sizeof *values);      \
    }                                                                                      \
    EXPORT fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[],  \
                                    size_t nvr, const ctype values[], size_t nValues) {    \
        HOST(instance);                                                                    \
        return (fmi3Status)host_set_values(h, "set_" name, "[set" #Type "] PyObject_CallMethod", \
                                           vr, nvr, values, nValues, sizeof *values);      \
    }

GETSET(Int32, fmi3Int32, "int32")
GETSET(Int64, fmi3Int64, "int64")
GETSET(UInt64, fmi3UInt64, "uint64")
GETSET(Boolean, fmi3Boolean, "boolean")

EXPORT fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3String values[], size_t nValues) {
    HOST(instance);
    return (fmi3Status)host_get_strings(h, vr, nvr, values, nValues);
}

EXPORT fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3String values[], size_t nValues) {
    HOST(instance);
    return (fmi3Status)host_set_strings(h, vr, nvr, values, nValues);
}

#define NO_GETSET(Type, ctype)                                                             \
    EXPORT fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[],         \
                                    size_t nvr, ctype values[], size_t nValues) {          \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                  \
        return unsupported(c, "fmi3Get" #Type " (the FMU has no such variable)");          \
    }                                                                                      \
    EXPORT fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[],         \
                                    size_t nvr, const ctype values[], size_t nValues) {    \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                  \
        return unsupported(c, "fmi3Set" #Type " (the FMU has no such variable)");          \
    }

NO_GETSET(Float32, fmi3Float32)
NO_GETSET(Int8, fmi3Int8)
NO_GETSET(UInt8, fmi3UInt8)
NO_GETSET(Int16, fmi3Int16)
NO_GETSET(UInt16, fmi3UInt16)
NO_GETSET(UInt32, fmi3UInt32)

EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(c, "fmi3GetBinary (the FMU has no such variable)");
}

EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const size_t valueSizes[], const fmi3Binary values[],
                                size_t nValues) {
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(c, "fmi3SetBinary (the FMU has no such variable)");
}

EXPORT fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Clock values[]) {
    (void)vr; (void)nvr; (void)values;
    return unsupported(c, "fmi3GetClock (the FMU has no clock)");
}

EXPORT fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Clock values[]) {
    (void)vr; (void)nvr; (void)values;
    return unsupported(c, "fmi3SetClock (the FMU has no clock)");
}

EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c,
                                                      fmi3ValueReference valueReference,
                                                      size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies (see the ModelStructure)");
}

EXPORT fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                              size_t elementIndicesOfDependent[],
                                              fmi3ValueReference independents[],
                                              size_t elementIndicesOfIndependents[],
                                              fmi3DependencyKind dependencyKinds[],
                                              size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies (see the ModelStructure)");
}

/* ---- derivatives ---------------------------------------------------------------------- */

EXPORT fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[],
                                               size_t nu, const fmi3ValueReference k[],
                                               size_t nk, const fmi3Float64 seed[],
                                               size_t nSeed, fmi3Float64 sensitivity[],
                                               size_t nSensitivity) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(c, "fmi3GetDirectionalDerivative");
}

EXPORT fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[],
                                           size_t nu, const fmi3ValueReference k[], size_t nk,
                                           const fmi3Float64 seed[], size_t nSeed,
                                           fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative");
}

/* slave.get_output_derivatives(vrs, orders) -> the order-th time derivative of each output
 * at the current point (maxOutputDerivativeOrder), when its class has the method. */
EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                           size_t nvr, const fmi3Int32 order[],
                                           fmi3Float64 values[], size_t nValues) {
    CS(instance, "fmi3GetOutputDerivatives");
    return (fmi3Status)host_output_derivatives(h, M_GET_OUT_DER, "fmi3GetOutputDerivatives", vr,
                                               nvr, order, values, nValues);
}

/* ---- co-simulation ------------------------------------------------------------------------ */

/* adapter.step(t, h): slave.do_step(t, h); its Fmi3StepResult (or a bool: False is
 * fmi3Discard) -> the status and the three flags. */
EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                             fmi3Float64 communicationStepSize,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    CS(instance, "fmi3DoStep");
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = host_call_result(h, "step", "[doStep] PyObject_CallMethod",
                                   host_tuple(2, P.PyFloat_FromDouble(currentCommunicationPoint),
                                              P.PyFloat_FromDouble(communicationStepSize)));
    fmi3Status s = fmi3Error;
    int flag[3] = {0, 0, 0};
    if (r) {
        long st = P.PyLong_AsLong(P.PyTuple_GetItem(r, 0));
        s = st < 0 || st > 4 ? fmi3Error : (fmi3Status)st;
        for (int i = 0; i < 3; ++i) flag[i] = P.PyObject_IsTrue(P.PyTuple_GetItem(r, i + 1)) > 0;
        P.PyErr_Clear();
        P.Py_DecRef(r);
    }
    P.PyGILState_Release(gs);
    set_bool(eventHandlingNeeded, flag[0]);
    set_bool(terminateSimulation, flag[1]);
    set_bool(earlyReturn, flag[2]);
    if (lastSuccessfulTime)
        *lastSuccessfulTime = s <= fmi3Warning ? currentCommunicationPoint + communicationStepSize
                                               : currentCommunicationPoint;
    return s;
}

/* ---- Model Exchange -------------------------------------------------------------------- */

EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                  size_t *nContinuousStates) {
    ME(instance, "fmi3GetNumberOfContinuousStates");
    return (fmi3Status)host_get_count(h, 0, nContinuousStates);
}

EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                 size_t *nEventIndicators) {
    ME(instance, "fmi3GetNumberOfEventIndicators");
    return (fmi3Status)host_get_count(h, 1, nEventIndicators);
}

EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                              fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                              fmi3Boolean *enterEventMode,
                                              fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    ME(instance, "fmi3CompletedIntegratorStep");
    int enter = 0, term = 0;
    int s = host_completed_step(h, &enter, &term);
    set_bool(enterEventMode, enter);
    set_bool(terminateSimulation, term);
    return (fmi3Status)s;
}

/* adapter.update(): slave.update_discrete_states() -> the five flags, nextEventTime */
EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                           fmi3Boolean *discreteStatesNeedUpdate,
                                           fmi3Boolean *terminateSimulation,
                                           fmi3Boolean *nominalsOfContinuousStatesChanged,
                                           fmi3Boolean *valuesOfContinuousStatesChanged,
                                           fmi3Boolean *nextEventTimeDefined,
                                           fmi3Float64 *nextEventTime) {
    ME(instance, "fmi3UpdateDiscreteStates");
    int f[5];
    double next;
    int s = host_update(h, f, &next);
    set_bool(discreteStatesNeedUpdate, f[0]);
    set_bool(terminateSimulation, f[1]);
    set_bool(nominalsOfContinuousStatesChanged, f[2]);
    set_bool(valuesOfContinuousStatesChanged, f[3]);
    set_bool(nextEventTimeDefined, f[4]);
    if (nextEventTime) *nextEventTime = next;
    return (fmi3Status)s;
}

/* ---- clocks and scheduled execution: none ------------------------------------------------ */

EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                         size_t nvr, fmi3Float64 intervals[],
                                         fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal (the FMU has no clock)");
}

EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                          size_t nvr, fmi3UInt64 counters[],
                                          fmi3UInt64 resolutions[],
                                          fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction (the FMU has no clock)");
}

EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                      size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal (the FMU has no clock)");
}

EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                       size_t nvr, fmi3UInt64 counters[],
                                       fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction (the FMU has no clock)");
}

EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                         size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal (the FMU has no clock)");
}

EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                          size_t nvr, const fmi3UInt64 counters[],
                                          const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction (the FMU has no clock)");
}

EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                      size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal (the FMU has no clock)");
}

EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                       size_t nvr, const fmi3UInt64 counters[],
                                       const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction (the FMU has no clock)");
}

EXPORT fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    return unsupported(c, "fmi3EvaluateDiscreteStates (the FMU has no clock)");
}

EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                             fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition (scheduled execution)");
}
