/* The FMI 3.0 entry points (co-simulation and Model Exchange) of every compiled PMLM FMU,
   over the standard-free core cosimulation.c: the FMI 3.0 types, the logger, the type
   families of the Python FMI 3.0 FMUs (fmu_src/fmi3.py: Float64, Int32, Int64 for an
   Enumeration, Boolean, String) and, for what the FMU does not provide, the messages of
   their binary (pmlm_model/fmus/native/src/pmlm_fmi3.c). */
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosimulation.h"

/* The FMI 3.0 standard's own header (fmi3Functions.h, fmi3FunctionTypes.h,
   fmi3PlatformTypes.h, carried in sources/): its types, and prototypes that every entry
   point below must match. */
#include "fmi3Functions.h"

#define FMI3_EXPORT FMI3_Export

/* FMI 3.0's logMessage takes the message as it is. */
static void logger3(const Instance *c, int status, const char *category, const char *msg)
{
    fmi3LogMessageCallback logMessage = (fmi3LogMessageCallback)c->callback;
    if (logMessage)
        logMessage(c->env, (fmi3Status)status, category, msg);
}

/* A function this FMU does not provide: fmi3Error, with the Python FMUs' message. */
static fmi3Status unsupported(fmi3Instance instance, const char *fn)
{
    char msg[300];
    Instance *c = instance;
    if (!c)
        return fmi3Error;
    snprintf(msg, sizeof msg, "FMI function not supported by this FMU: %s", fn);
    logger3(c, fmi3Error, "logStatusError", msg);
    return fmi3Error;
}

/* A function of the other interface type: fmi3Error, logged. */
static int wrong_kind(Instance *c, int me, const char *fn)
{
    char msg[300];
    if (c->me == me)
        return 0;
    snprintf(msg, sizeof msg, "%s: not a function of a %s instance", fn,
             c->me ? "Model Exchange" : "co-simulation");
    logger3(c, fmi3Error, "logStatusError", msg);
    return 1;
}

#define THE(x) Instance *c = (Instance *)(x); if (!c) return fmi3Error
#define CS(x, fn) THE(x); if (wrong_kind(c, 0, fn)) return fmi3Error
#define ME(x, fn) THE(x); if (wrong_kind(c, 1, fn)) return fmi3Error

static void set_bool(fmi3Boolean *p, int v)
{
    if (p)
        *p = v != 0;
}

/* ---- instance ------------------------------------------------------------------------ */

FMI3_EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

static fmi3Instance instantiate(int me, fmi3String name, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage)
{
    Instance *c;
    if (!name || !token || strcmp(token, MODEL_GUID) != 0) {
        if (logMessage)
            logMessage(env, fmi3Error, "logStatusError",
                !name ? MODEL_NAME ": fmi3Instantiate refused: no instance name"
                      : MODEL_NAME ": fmi3Instantiate refused: the instantiationToken is not "
                                   "this FMU's (" MODEL_GUID ")");
        return NULL;
    }
    c = pmlm_instantiate(name, 3, loggingOn, logger3, env, (void (*)(void))logMessage);
    if (c)
        c->me = me;
    return c;
}

FMI3_EXPORT fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    return instantiate(1, instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
}

FMI3_EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "eventModeUsed = true: this FMU has no event mode in co-simulation "
                       "(hasEventMode is false)");
        return NULL;
    }
    return instantiate(0, instanceName, instantiationToken, loggingOn, instanceEnvironment,
                       logMessage);
}

FMI3_EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "FMI function not supported by this FMU: fmi3InstantiateScheduledExecution "
                   "(Model Exchange and co-simulation only)");
    return NULL;
}

FMI3_EXPORT void fmi3FreeInstance(fmi3Instance c) { pmlm_free_instance(c); }

FMI3_EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                                           size_t nCategories, const fmi3String categories[])
{
    THE(instance);
    pmlm_set_debug_logging(c, loggingOn, nCategories, categories);
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                                   fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined,
                                                   fmi3Float64 stopTime)
{
    THE(instance);
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    pmlm_start_time(c, startTime);
    return (fmi3Status)pmlm_enter_initialization(c);
}

FMI3_EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    THE(instance);
    return (fmi3Status)pmlm_exit_initialization(c);
}

FMI3_EXPORT fmi3Status fmi3Terminate(fmi3Instance instance)
{
    THE(instance);
    return (fmi3Status)pmlm_terminate(c);
}

FMI3_EXPORT fmi3Status fmi3Reset(fmi3Instance instance)
{
    THE(instance);
    pmlm_reset(c);
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    return unsupported(c, "fmi3EnterConfigurationMode (the FMU has no structural parameter)");
}

FMI3_EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    return unsupported(c, "fmi3ExitConfigurationMode (the FMU has no structural parameter)");
}

/* ---- values ---------------------------------------------------------------------------- */

#define GETSET(Name, ctype, type, field, out, in)                                             \
    FMI3_EXPORT fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], \
                                         size_t nvr, ctype values[], size_t nValues)          \
    {                                                                                         \
        size_t k;                                                                             \
        THE(instance);                                                                        \
        (void)nValues;                                                                        \
        for (k = 0; k < nvr; k++) {                                                           \
            pmlm_value v;                                                                     \
            pmlm_get(c, type, vr[k], &v);                                                     \
            values[k] = out;                                                                  \
        }                                                                                     \
        return fmi3OK;                                                                        \
    }                                                                                         \
    FMI3_EXPORT fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], \
                                         size_t nvr, const ctype values[], size_t nValues)    \
    {                                                                                         \
        size_t k;                                                                             \
        THE(instance);                                                                        \
        (void)nValues;                                                                        \
        for (k = 0; k < nvr; k++) {                                                           \
            pmlm_value v = {0.0, 0, NULL};                                                    \
            v.field = in;                                                                     \
            pmlm_set(c, type, vr[k], v);                                                      \
        }                                                                                     \
        return fmi3OK;                                                                        \
    }

GETSET(Float64, fmi3Float64, T_REAL, r, v.r, values[k])
GETSET(Int32, fmi3Int32, T_INTEGER, i, v.i, values[k])
GETSET(Int64, fmi3Int64, T_ENUM, i, v.i, (int)values[k])
GETSET(Boolean, fmi3Boolean, T_BOOLEAN, i, v.i != 0, values[k] != 0)
GETSET(String, fmi3String, T_STRING, s, v.s ? v.s : "",
       (char *)(values[k] ? values[k] : ""))

#define NO_GETSET(Name, ctype)                                                                \
    FMI3_EXPORT fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[],      \
                                         size_t nvr, ctype values[], size_t nValues)          \
    {                                                                                         \
        (void)vr;                                                                             \
        (void)nvr;                                                                            \
        (void)values;                                                                         \
        (void)nValues;                                                                        \
        return unsupported(c, "fmi3Get" #Name " (the FMU has no such variable)");             \
    }                                                                                         \
    FMI3_EXPORT fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[],      \
                                         size_t nvr, const ctype values[], size_t nValues)    \
    {                                                                                         \
        (void)vr;                                                                             \
        (void)nvr;                                                                            \
        (void)values;                                                                         \
        (void)nValues;                                                                        \
        return unsupported(c, "fmi3Set" #Name " (the FMU has no such variable)");             \
    }

NO_GETSET(Float32, fmi3Float32)
NO_GETSET(Int8, fmi3Int8)
NO_GETSET(UInt8, fmi3UInt8)
NO_GETSET(Int16, fmi3Int16)
NO_GETSET(UInt16, fmi3UInt16)
NO_GETSET(UInt32, fmi3UInt32)
NO_GETSET(UInt64, fmi3UInt64)

FMI3_EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                     size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)vr;
    (void)nvr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return unsupported(c, "fmi3GetBinary (the FMU has no such variable)");
}

FMI3_EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                     const size_t valueSizes[], const fmi3Binary values[],
                                     size_t nValues)
{
    (void)vr;
    (void)nvr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return unsupported(c, "fmi3SetBinary (the FMU has no such variable)");
}

FMI3_EXPORT fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Clock values[])
{
    (void)vr;
    (void)nvr;
    (void)values;
    return unsupported(c, "fmi3GetClock (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Clock values[])
{
    (void)vr;
    (void)nvr;
    (void)values;
    return unsupported(c, "fmi3SetClock (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c,
                                                           fmi3ValueReference valueReference,
                                                           size_t *nDependencies)
{
    (void)valueReference;
    (void)nDependencies;
    return unsupported(c, "fmi3GetNumberOfVariableDependencies (see the ModelStructure)");
}

FMI3_EXPORT fmi3Status fmi3GetVariableDependencies(
    fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
    fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
    fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return unsupported(c, "fmi3GetVariableDependencies (see the ModelStructure)");
}

/* ---- FMU state ------------------------------------------------------------------------ */

FMI3_EXPORT fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    THE(instance);
    return (fmi3Status)pmlm_get_state(c, state);
}

FMI3_EXPORT fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    THE(instance);
    return (fmi3Status)pmlm_set_state(c, "fmi3SetFMUState", state);
}

FMI3_EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    (void)instance;
    pmlm_free_state(state);
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state,
                                                  size_t *size)
{
    (void)instance;
    *size = pmlm_state_size(state);
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state,
                                             fmi3Byte serializedState[], size_t size)
{
    (void)instance;
    return (fmi3Status)pmlm_serialize_state(state, (char *)serializedState, size);
}

FMI3_EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                               const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *state)
{
    THE(instance);
    return (fmi3Status)pmlm_deserialize_state(c, "fmi3DeserializeFMUState",
                                              (const char *)serializedState, size, state);
}

/* ---- derivatives ------------------------------------------------------------------------ */

FMI3_EXPORT fmi3Status fmi3GetDirectionalDerivative(
    fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(c, "fmi3GetDirectionalDerivative");
}

FMI3_EXPORT fmi3Status fmi3GetAdjointDerivative(
    fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(c, "fmi3GetAdjointDerivative");
}

/* ---- co-simulation -------------------------------------------------------------------- */

FMI3_EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    CS(instance, "fmi3EnterStepMode");
    return fmi3OK;
}

/* The Python FMI 3.0 slaves have no get_output_derivatives, nor these FMUs. */
FMI3_EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                                const fmi3ValueReference vr[], size_t nvr,
                                                const fmi3Int32 order[], fmi3Float64 values[],
                                                size_t nValues)
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)values;
    (void)nValues;
    CS(instance, "fmi3GetOutputDerivatives");
    return unsupported(c, "fmi3GetOutputDerivatives (the FMU declares no output "
                          "derivatives in FMI 3.0)");
}

FMI3_EXPORT fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize,
                                  fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded,
                                  fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                                  fmi3Float64 *lastSuccessfulTime)
{
    fmi3Status s;
    (void)noSetFMUStatePriorToCurrentPoint;
    CS(instance, "fmi3DoStep");
    s = (fmi3Status)pmlm_do_step(c, currentCommunicationPoint, communicationStepSize);
    set_bool(eventHandlingNeeded, 0);
    set_bool(terminateSimulation, 0);
    set_bool(earlyReturn, 0);
    if (lastSuccessfulTime)
        *lastSuccessfulTime = s <= fmi3Warning
                                  ? currentCommunicationPoint + communicationStepSize
                                  : currentCommunicationPoint;
    return s;
}

/* ---- Model Exchange ---------------------------------------------------------------------- */

FMI3_EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    ME(instance, "fmi3EnterEventMode");
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    ME(instance, "fmi3EnterContinuousTimeMode");
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                                   fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode,
                                                   fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ME(instance, "fmi3CompletedIntegratorStep");
    set_bool(enterEventMode, 0);
    set_bool(terminateSimulation, 0);
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                                fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined,
                                                fmi3Float64 *nextEventTime)
{
    int defined = 0;
    double next = 0.0;
    int s;
    ME(instance, "fmi3UpdateDiscreteStates");
    s = pmlm_update_discrete_states(c, &defined, &next);
    set_bool(discreteStatesNeedUpdate, 0);
    set_bool(terminateSimulation, 0);
    set_bool(nominalsOfContinuousStatesChanged, 0);
    set_bool(valuesOfContinuousStatesChanged, 0);
    set_bool(nextEventTimeDefined, defined);
    if (nextEventTime)
        *nextEventTime = next;
    return (fmi3Status)s;
}

FMI3_EXPORT fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    ME(instance, "fmi3SetTime");
    return (fmi3Status)pmlm_set_time(c, time);
}

FMI3_EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance instance,
                                               const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    ME(instance, "fmi3SetContinuousStates");
    return (fmi3Status)pmlm_set_continuous_states(c, continuousStates, nContinuousStates);
}

FMI3_EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance instance,
                                               fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{
    ME(instance, "fmi3GetContinuousStates");
    return (fmi3Status)pmlm_get_continuous_states(c, continuousStates, nContinuousStates);
}

FMI3_EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance,
                                                         fmi3Float64 derivatives[],
                                                         size_t nContinuousStates)
{
    ME(instance, "fmi3GetContinuousStateDerivatives");
    return (fmi3Status)pmlm_get_derivatives(c, derivatives, nContinuousStates);
}

FMI3_EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance,
                                                         fmi3Float64 nominals[],
                                                         size_t nContinuousStates)
{
    ME(instance, "fmi3GetNominalsOfContinuousStates");
    return (fmi3Status)pmlm_get_nominals(c, nominals, nContinuousStates);
}

FMI3_EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                                       size_t *nContinuousStates)
{
    ME(instance, "fmi3GetNumberOfContinuousStates");
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                                      size_t *nEventIndicators)
{
    ME(instance, "fmi3GetNumberOfEventIndicators");
    *nEventIndicators = 0;
    return fmi3OK;
}

FMI3_EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance instance,
                                              fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators)
{
    (void)eventIndicators;
    (void)nEventIndicators;
    ME(instance, "fmi3GetEventIndicators");
    return fmi3OK;
}

/* ---- clocks and scheduled execution: none ------------------------------------------------ */

FMI3_EXPORT fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                              size_t nvr, fmi3Float64 intervals[],
                                              fmi3IntervalQualifier qualifiers[])
{
    (void)vr;
    (void)nvr;
    (void)intervals;
    (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalDecimal (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                               size_t nvr, fmi3UInt64 counters[],
                                               fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return unsupported(c, "fmi3GetIntervalFraction (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                           size_t nvr, fmi3Float64 shifts[])
{
    (void)vr;
    (void)nvr;
    (void)shifts;
    return unsupported(c, "fmi3GetShiftDecimal (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                            size_t nvr, fmi3UInt64 counters[],
                                            fmi3UInt64 resolutions[])
{
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(c, "fmi3GetShiftFraction (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                              size_t nvr, const fmi3Float64 intervals[])
{
    (void)vr;
    (void)nvr;
    (void)intervals;
    return unsupported(c, "fmi3SetIntervalDecimal (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                               size_t nvr, const fmi3UInt64 counters[],
                                               const fmi3UInt64 resolutions[])
{
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(c, "fmi3SetIntervalFraction (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[],
                                           size_t nvr, const fmi3Float64 shifts[])
{
    (void)vr;
    (void)nvr;
    (void)shifts;
    return unsupported(c, "fmi3SetShiftDecimal (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[],
                                            size_t nvr, const fmi3UInt64 counters[],
                                            const fmi3UInt64 resolutions[])
{
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(c, "fmi3SetShiftFraction (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    return unsupported(c, "fmi3EvaluateDiscreteStates (the FMU has no clock)");
}

FMI3_EXPORT fmi3Status fmi3ActivateModelPartition(fmi3Instance c,
                                                  fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference;
    (void)activationTime;
    return unsupported(c, "fmi3ActivateModelPartition (scheduled execution)");
}
