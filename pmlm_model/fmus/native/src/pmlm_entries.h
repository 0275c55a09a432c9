/*
 * pmlm_entries.h: the FMI functions that FMI 2.0 and FMI 3.0 define alike (the same
 * arguments under other type names), written once over the host (pmlm_host.h). Included
 * once by pmlm_fmi2.c and once by pmlm_fmi3.c, after they define
 *
 *   FMI(name)                      the standard's function name (fmi2##name, fmi3##name)
 *   Status Instance Boolean Real String FMUState Byte   its types
 *   GET_STATE SET_STATE FREE_STATE STATE_SIZE SERIALIZE_STATE DESERIALIZE_STATE
 *   GET_DERIVATIVES                the names that differ by more than the prefix
 *
 * An instance is a struct whose first member is its Host.
 */
#ifndef PMLM_ENTRIES_H
#define PMLM_ENTRIES_H

#define STR_(x) #x
#define STR(x) STR_(x)
#define THE_HOST Host *h = (Host *)instance; if (!h) return (Status)H_ERROR
/* a Model Exchange function: refused on a co-simulation instance */
#define THE_ME(fn) THE_HOST; if (host_require_kind(h, KIND_ME, STR(fn))) return (Status)H_ERROR

EXPORT void FMI(FreeInstance)(Instance instance) {
    if (!instance) return;
    host_free((Host *)instance);
    free(instance);
}

EXPORT Status FMI(SetDebugLogging)(Instance instance, Boolean loggingOn, size_t nCategories,
                                   const String categories[]) {
    THE_HOST;
    return (Status)host_set_debug_logging(h, loggingOn, nCategories, categories);
}

EXPORT Status FMI(ExitInitializationMode)(Instance instance) {
    THE_HOST;
    return (Status)host_call(h, "exit", "[exitInitializationMode] PyObject_CallMethod", NULL);
}

EXPORT Status FMI(Terminate)(Instance instance) {
    THE_HOST;
    return (Status)host_call(h, "terminate", "[terminate] PyObject_CallMethod", NULL);
}

/* ---- FMU state: the adapter's 1-tuple (a new reference) -------------------------------- */

EXPORT Status GET_STATE(Instance instance, FMUState *state) {
    THE_HOST;
    return (Status)host_get_state(h, state);
}

EXPORT Status SET_STATE(Instance instance, FMUState state) {
    THE_HOST;
    return (Status)host_set_state(h, state);
}

EXPORT Status FREE_STATE(Instance instance, FMUState *state) {
    THE_HOST;
    return (Status)host_free_state(h, state);
}

EXPORT Status STATE_SIZE(Instance instance, FMUState state, size_t *size) {
    THE_HOST;
    return (Status)host_state_size(h, state, size);
}

EXPORT Status SERIALIZE_STATE(Instance instance, FMUState state, Byte bytes[], size_t size) {
    THE_HOST;
    return (Status)host_serialize_state(h, state, bytes, size, STR(SERIALIZE_STATE));
}

EXPORT Status DESERIALIZE_STATE(Instance instance, const Byte bytes[], size_t size,
                                FMUState *state) {
    THE_HOST;
    return (Status)host_deserialize_state(h, bytes, size, state);
}

/* ---- Model Exchange: the slave's pythonfmu3 ModelExchange methods ----------------------- */

/* enter_event_mode() if the slave has it */
EXPORT Status FMI(EnterEventMode)(Instance instance) {
    THE_ME(FMI(EnterEventMode));
    return (Status)host_event_mode(h);
}

/* enter_continuous_time_mode() if the slave has it */
EXPORT Status FMI(EnterContinuousTimeMode)(Instance instance) {
    THE_ME(FMI(EnterContinuousTimeMode));
    return (Status)host_continuous_time_mode(h);
}

EXPORT Status FMI(SetTime)(Instance instance, Real time) {
    THE_ME(FMI(SetTime));
    return (Status)host_set_time(h, time);
}

EXPORT Status FMI(SetContinuousStates)(Instance instance, const Real x[], size_t nx) {
    THE_ME(FMI(SetContinuousStates));
    return (Status)host_set_states(h, x, nx);
}

EXPORT Status FMI(GetContinuousStates)(Instance instance, Real x[], size_t nx) {
    THE_ME(FMI(GetContinuousStates));
    return (Status)host_get_states(h, x, nx);
}

EXPORT Status GET_DERIVATIVES(Instance instance, Real dx[], size_t nx) {
    THE_ME(GET_DERIVATIVES);
    return (Status)host_get_derivatives(h, dx, nx);
}

EXPORT Status FMI(GetNominalsOfContinuousStates)(Instance instance, Real nominals[], size_t nx) {
    THE_ME(FMI(GetNominalsOfContinuousStates));
    return (Status)host_get_nominals(h, nominals, nx);
}

EXPORT Status FMI(GetEventIndicators)(Instance instance, Real indicators[], size_t ni) {
    THE_ME(FMI(GetEventIndicators));
    return (Status)host_get_indicators(h, indicators, ni);
}

#endif
