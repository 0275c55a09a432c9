/* The FMI 2.0 entry points (co-simulation and Model Exchange) of every compiled PMLM FMU,
   over the standard-free core cosimulation.c: the FMI 2.0 types, the logger (a printf
   format) and the function names in messages. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosimulation.h"

/* The FMI 2.0 standard's own header (fmi2Functions.h, fmi2FunctionTypes.h,
   fmi2TypesPlatform.h, carried in sources/): its types, and prototypes that every entry
   point below must match. */
#include "fmi2Functions.h"

#define FMI2_EXPORT FMI2_Export

/* FMI 2.0's logger takes a printf format: pass the message with each '%' doubled. */
static void logger2(const Instance *c, int status, const char *category, const char *msg)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)c->callback;
    char *esc;
    size_t i, j = 0, n = strlen(msg);
    if (!logger)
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
    logger(c->env, c->name, (fmi2Status)status, category, esc);
    free(esc);
}

/* A function of the other interface type: logged (as the Python FMUs' binary does). */
static int wrong_kind(const Instance *c, int me, const char *fn)
{
    char msg[300];
    if (c->me == me)
        return 0;
    snprintf(msg, sizeof msg, "%s: not a function of a %s instance", fn,
             c->me ? "Model Exchange" : "co-simulation");
    logger2(c, fmi2Error, "logStatusError", msg);
    return 1;
}

#define CS(x, fn) if (wrong_kind((Instance *)(x), 0, fn)) return fmi2Error
#define ME(x, fn) if (wrong_kind((Instance *)(x), 1, fn)) return fmi2Error

/* ---- instance --------------------------------------------------------------------- */

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                          fmi2String fmuGUID, fmi2String resources,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    const fmi2Type served = MODEL_ME ? fmi2ModelExchange : fmi2CoSimulation;
    Instance *c;
    (void)resources;
    (void)visible;
    if (!instanceName || fmuType != served || !fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "",
                              fmi2Error, "logStatusError",
                              "%s: fmi2Instantiate refused: %s", MODEL_NAME,
                              !instanceName ? "no instance name"
                              : fmuType != served
                                  ? (MODEL_ME ? "this FMU supports Model Exchange only"
                                              : "this FMU supports co-simulation only")
                                  : "the GUID is not this FMU's (" MODEL_GUID ")");
        return NULL;
    }
    c = pmlm_instantiate(instanceName, 2, loggingOn, logger2,
                         functions ? functions->componentEnvironment : NULL,
                         functions ? (void (*)(void))functions->logger : NULL);
    if (c)
        c->me = MODEL_ME;
    return c;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c) { pmlm_free_instance(c); }

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String categories[])
{
    pmlm_set_debug_logging(c, on, n, categories);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                           fmi2Real tolerance, fmi2Real startTime,
                                           fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    pmlm_start_time(c, startTime);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return (fmi2Status)pmlm_enter_initialization(c);
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return (fmi2Status)pmlm_exit_initialization(c);
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return (fmi2Status)pmlm_terminate(c); }

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    pmlm_reset(c);
    return fmi2OK;
}

/* ---- get / set ---------------------------------------------------------------------- */

#define GET(Name, ctype, type, field)                                                        \
    FMI2_EXPORT fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[],    \
                                         size_t n, ctype value[])                           \
    {                                                                                        \
        size_t k;                                                                            \
        for (k = 0; k < n; k++) {                                                            \
            pmlm_value v;                                                                    \
            pmlm_get(c, type, vr[k], &v);                                                    \
            value[k] = field;                                                                \
        }                                                                                    \
        return fmi2OK;                                                                       \
    }

#define SET(Name, ctype, type, field, x)                                                     \
    FMI2_EXPORT fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[],    \
                                         size_t n, const ctype value[])                     \
    {                                                                                        \
        size_t k;                                                                            \
        for (k = 0; k < n; k++) {                                                            \
            pmlm_value v = {0.0, 0, NULL};                                                   \
            v.field = x;                                                                     \
            pmlm_set(c, type, vr[k], v);                                                     \
        }                                                                                    \
        return fmi2OK;                                                                       \
    }

GET(Real, fmi2Real, T_REAL, v.r)
GET(Integer, fmi2Integer, T_INTEGER, v.i)
GET(Boolean, fmi2Boolean, T_BOOLEAN, v.i)
GET(String, fmi2String, T_STRING, v.s ? v.s : "")
SET(Real, fmi2Real, T_REAL, r, value[k])
SET(Integer, fmi2Integer, T_INTEGER, i, value[k])
SET(Boolean, fmi2Boolean, T_BOOLEAN, i, value[k] != 0)
SET(String, fmi2String, T_STRING, s, (char *)(value[k] ? value[k] : ""))

/* ---- doStep ------------------------------------------------------------------------- */

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h,
                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CS(c, "fmi2DoStep");
    return (fmi2Status)pmlm_do_step(c, t, h);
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
    if (s == fmi2LastSuccessfulTime) {
        *v = ((Instance *)c)->t;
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

FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c,
                                                   const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[],
                                                   const fmi2Real value[])
{
    CS(c, "fmi2SetRealInputDerivatives");
    return (fmi2Status)pmlm_set_input_derivatives(c, "fmi2SetRealInputDerivatives", vr, n,
                                                  order, value);
}

FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c,
                                                    const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[],
                                                    fmi2Real value[])
{
    CS(c, "fmi2GetRealOutputDerivatives");
    return (fmi2Status)pmlm_get_output_derivatives(c, "fmi2GetRealOutputDerivatives", vr, n,
                                                   order, value);
}

FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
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
    return (fmi2Status)pmlm_unsupported(c, "fmi2GetDirectionalDerivative: this FMU provides "
                                        "no directional derivatives "
                                        "(providesDirectionalDerivative is false)");
}

/* ---- FMU state ---------------------------------------------------------------------- */

FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    return (fmi2Status)pmlm_get_state(c, state);
}

FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    return (fmi2Status)pmlm_set_state(c, "fmi2SetFMUstate", state);
}

FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    (void)c;
    pmlm_free_state(state);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state,
                                                  size_t *size)
{
    (void)c;
    *size = pmlm_state_size(state);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state,
                                             fmi2Byte data[], size_t size)
{
    (void)c;
    return (fmi2Status)pmlm_serialize_state(state, data, size);
}

FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[],
                                               size_t size, fmi2FMUstate *state)
{
    return (fmi2Status)pmlm_deserialize_state(c, "fmi2DeSerializeFMUstate", data, size,
                                              state);
}

/* ---- Model Exchange ------------------------------------------------------------------ */

FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ME(c, "fmi2EnterEventMode");
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    int defined = 0;
    double next = 0.0;
    fmi2Status s;
    ME(c, "fmi2NewDiscreteStates");
    s = (fmi2Status)pmlm_update_discrete_states(c, &defined, &next);
    memset(info, 0, sizeof *info);
    info->nextEventTimeDefined = defined;
    info->nextEventTime = next;
    return s;
}

FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ME(c, "fmi2EnterContinuousTimeMode");
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                                   fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi2Boolean *enterEventMode,
                                                   fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ME(c, "fmi2CompletedIntegratorStep");
    *enterEventMode = 0;
    *terminateSimulation = 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ME(c, "fmi2SetTime");
    return (fmi2Status)pmlm_set_time(c, time);
}

FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ME(c, "fmi2SetContinuousStates");
    return (fmi2Status)pmlm_set_continuous_states(c, x, nx);
}

FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ME(c, "fmi2GetContinuousStates");
    return (fmi2Status)pmlm_get_continuous_states(c, x, nx);
}

FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    ME(c, "fmi2GetDerivatives");
    return (fmi2Status)pmlm_get_derivatives(c, derivatives, nx);
}

FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                                         size_t nx)
{
    ME(c, "fmi2GetNominalsOfContinuousStates");
    return (fmi2Status)pmlm_get_nominals(c, x_nominal, nx);
}

FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[],
                                              size_t ni)
{
    (void)eventIndicators;
    (void)ni;
    ME(c, "fmi2GetEventIndicators");
    return fmi2OK;
}
