/*
 * pmlm_host.h: the Python host shared by the FMI 2.0 (pmlm_fmi2.c) and FMI 3.0
 * (pmlm_fmi3.c) entry points of the PMLM FMUs' native binaries (pmlm_host.c).
 *
 * The host finds a Python and calls its C API through pointers (P), runs the Python
 * adapter (pmlm_model/fmus/native/adapter.py, embedded at build time) and forwards calls
 * to a slave. Statuses are the FMI ones (OK 0 ... Fatal 4, the same numbers in FMI 2.0
 * and 3.0). An entry-point file embeds a Host at the start of its instance struct and
 * gives it a log function for its standard's logger.
 */
#ifndef PMLM_HOST_H
#define PMLM_HOST_H

#include <stddef.h>
#include <wchar.h>

#ifdef _WIN32
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

enum { H_OK, H_WARNING, H_DISCARD, H_ERROR, H_FATAL };
/* fmi2Type and the adapter's kinds */
enum { KIND_ME = 0, KIND_CS = 1 };

typedef struct _object PyObject;
typedef ptrdiff_t Py_ssize_t;
typedef int PyGILState_STATE;

typedef struct _ts PyThreadState;

/* The Python C API, by pointer (stable ABI functions only), filled by the host. */
typedef struct {
    int (*Py_IsInitialized)(void);
    void (*Py_InitializeEx)(int);
    PyThreadState *(*PyEval_SaveThread)(void);
    PyGILState_STATE (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(PyGILState_STATE);
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
    PyObject *(*PyImport_ImportModule)(const char *);
    PyObject *(*PyImport_AddModule)(const char *);
    PyObject *(*PyModule_GetDict)(PyObject *);
    PyObject *(*PyObject_GetAttrString)(PyObject *, const char *);
    PyObject *(*PyObject_GetAttr)(PyObject *, PyObject *);
    PyObject *(*PyUnicode_InternFromString)(const char *);
    PyObject *(*PyObject_CallObject)(PyObject *, PyObject *);
    PyObject *(*PyTuple_New)(Py_ssize_t);
    int (*PyTuple_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*PyTuple_GetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*PyTuple_Size)(PyObject *);
    PyObject *(*PyBytes_FromStringAndSize)(const char *, Py_ssize_t);
    char *(*PyBytes_AsString)(PyObject *);
    Py_ssize_t (*PyBytes_Size)(PyObject *);
    PyObject *(*PyUnicode_FromString)(const char *);
    PyObject *(*PyUnicode_DecodeFSDefault)(const char *);
    PyObject *(*PyUnicode_AsUTF8String)(PyObject *);
    PyObject *(*PyLong_FromLong)(long);
    long (*PyLong_AsLong)(PyObject *);
    PyObject *(*PyFloat_FromDouble)(double);
    int (*PyObject_IsTrue)(PyObject *);
    PyObject *(*PyList_New)(Py_ssize_t);
    int (*PyList_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*PySequence_GetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*PyObject_Size)(PyObject *);
    PyObject *(*PyLong_FromUnsignedLong)(unsigned long);
    double (*PyFloat_AsDouble)(PyObject *);
    PyObject *(*PyObject_Repr)(PyObject *);
    PyObject *(*PyDict_GetItemString)(PyObject *, const char *);
    int (*PyDict_SetItemString)(PyObject *, const char *, PyObject *);
    PyObject *(*PyErr_Occurred)(void);
    void (*PyErr_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_NormalizeException)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_Clear)(void);
    /* optional: used when this binary starts the interpreter itself */
    void (*Py_SetPythonHome)(const wchar_t *);
    wchar_t *(*Py_DecodeLocale)(const char *, size_t *);
} PyApi;
extern PyApi P;

/* The slave methods the entry points call directly, looked up once per slave object. */
enum {
    M_GET_REAL, M_SET_REAL, M_DO_STEP, M_SET_REAL_DER, M_GET_REAL_DER, /* FMI 2.0 */
    M_GET_F64, M_SET_F64, M_GET_OUT_DER,                               /* FMI 3.0 */
    M_SET_TIME, M_GET_X, M_SET_X, M_GET_DX,                            /* Model Exchange */
    N_HOT
};

typedef struct Host Host;
/* Pass one message to the importer's logger (status H_*, category may be NULL). */
typedef void (*HostLog)(const Host *h, int status, const char *category, const char *msg);

struct Host {
    char *name;       /* the instance name (malloc'd) */
    HostLog log;      /* the standard's logger */
    int kind;         /* KIND_ME or KIND_CS */
    PyObject *inst;   /* the adapter's Fmi2Instance / Fmi3Instance */
    PyObject *strings; /* the last GetString result (keeps the bytes alive) */
    /* inst.slave and its bound hot methods (new references; NULL: not looked up yet);
     * only Reset replaces inst.slave and drops them */
    PyObject *slave;
    PyObject *hot[N_HOT];
};

/* Make the instance NAME: decode the resource location LOCATION (NOUN names it in
 * messages: "fmuResourceLocation", "resourcePath"), find and start Python, make the
 * adapter's class ADAPTER_CLASS(name, resources, visible, kind). H must be zeroed with
 * log and kind set. 1, or 0 after logging why; host_free(h) releases what was made. */
int host_instantiate(Host *h, const char *name, const char *adapter_class,
                     const char *location, const char *noun, int visible, int logging_on);
/* Release the instance's Python objects and its name (not H itself). */
void host_free(Host *h);

void host_log_error(const Host *h, int status, const char *msg);
/* The logged H_ERROR "FMI function not supported by this FMU: FN"; host_refuse: the same
 * message and result with another STATUS (FMI 2.0's status queries: fmi2Discard). */
int host_unsupported(const Host *h, const char *fn);
int host_refuse(const Host *h, int status, const char *fn);
/* H_ERROR after logging, unless H is an instance of KIND (then H_OK). */
int host_require_kind(const Host *h, int kind, const char *fn);

/* ---- calls (each takes the GIL itself unless it says "GIL held") ---- */

/* The adapter's method NAME(*ARGS) (ARGS a tuple, stolen, or NULL: made while holding the
 * GIL); H_OK or H_ERROR after logging the exception as WHAT. Takes the GIL. */
int host_call(Host *h, const char *name, const char *what, PyObject *args);
/* The same, returning the result (a new reference) or NULL after logging. GIL held. */
PyObject *host_call_result(Host *h, const char *name, const char *what, PyObject *args);
/* The slave's method HOT[m](*ARGS), returning its result or NULL after logging. GIL held. */
PyObject *host_slave_call(Host *h, int m, const char *what, PyObject *args);
/* The slave's optional method HOT[m] (a new reference) or NULL after logging H_ERROR "FMI
 * function not supported by this FMU: FN (its slave class has no method ...)". GIL held. */
PyObject *host_optional_method(Host *h, int m, const char *fn);
/* FN(*ARGS) with FN a new reference (released; NULL: failed lookup, exception set). GIL held. */
PyObject *host_invoke(Host *h, PyObject *fn, const char *what, PyObject *args);
/* R (released; NULL: the call failed and is logged), a sequence of N numbers, into OUT. */
int host_float_values(Host *h, PyObject *r, const char *what, size_t n, double out[]);
/* The adapter's bytes R (released; NULL: failed, logged) of exactly N bytes into OUT. */
int host_bytes_values(Host *h, PyObject *r, const char *what, void *out, size_t n);

/* Python objects (GIL held) */
PyObject *host_tuple(int n, ...);
PyObject *host_bytes(const void *p, size_t n);
PyObject *host_vr_list(const unsigned int vr[], size_t n);
PyObject *host_float_list(const double v[], size_t n);
PyObject *host_int_list(const int v[], size_t n);

/* ---- the shared FMI calls ---- */

/* adapter setup(tol_defined, tol, start, stop_defined, stop): the slave's setup_experiment
 * (at fmi2SetupExperiment; at fmi3EnterInitializationMode before host_enter) */
int host_experiment(Host *h, int tol_defined, double tol, double start, int stop_defined,
                    double stop);
/* adapter enter(): the slave's enter_initialization_mode() */
int host_enter(Host *h);
/* the slave's optional output-derivative method HOT[m](vrs, orders) -> N values, for FN */
int host_output_derivatives(Host *h, int m, const char *fn, const unsigned int vr[], size_t nvr,
                            const int order[], double out[], size_t n);

int host_set_debug_logging(Host *h, int logging_on, size_t n, const char *const categories[]);
int host_reset(Host *h);
/* adapter NAME(vr bytes) -> N items of SZ bytes; adapter NAME(vr bytes, value bytes) */
int host_get_values(Host *h, const char *name, const char *what, const unsigned int vr[],
                    size_t nvr, void *out, size_t n, size_t sz);
int host_set_values(Host *h, const char *name, const char *what, const unsigned int vr[],
                    size_t nvr, const void *in, size_t n, size_t sz);
int host_get_float(Host *h, int m, const char *what, const unsigned int vr[], size_t nvr,
                   double out[], size_t n);
int host_set_float(Host *h, int m, const char *what, const unsigned int vr[], size_t nvr,
                   const double in[], size_t n);
int host_get_strings(Host *h, const unsigned int vr[], size_t nvr, const char *out[], size_t n);
int host_set_strings(Host *h, const unsigned int vr[], size_t nvr, const char *const in[],
                     size_t n);
/* FMU states are the adapter's 1-tuples (PyObject *) */
int host_get_state(Host *h, void **state);
int host_set_state(Host *h, void *state);
int host_free_state(Host *h, void **state);
int host_state_size(Host *h, void *state, size_t *size);
int host_serialize_state(Host *h, void *state, void *bytes, size_t size, const char *fn);
int host_deserialize_state(Host *h, const void *bytes, size_t size, void **state);

/* Model Exchange: the slave's pythonfmu3 ModelExchange methods */
int host_set_time(Host *h, double t);
int host_set_states(Host *h, const double x[], size_t n);
int host_get_states(Host *h, double x[], size_t n);
int host_get_derivatives(Host *h, double dx[], size_t n);
int host_get_nominals(Host *h, double x[], size_t n);
int host_get_indicators(Host *h, double z[], size_t n);
/* get_number_of_continuous_states() (WHICH 0) / get_number_of_event_indicators() (1) */
int host_get_count(Host *h, int which, size_t *n);
int host_event_mode(Host *h);
int host_continuous_time_mode(Host *h);
/* completed_integrator_step() if the slave has it */
int host_completed_step(Host *h, int *enter_event_mode, int *terminate);
/* update_discrete_states(): flags[0..4] = discreteStatesNeedUpdate, terminateSimulation,
 * nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged,
 * nextEventTimeDefined; *next = nextEventTime */
int host_update(Host *h, int flags[5], double *next);

#endif
