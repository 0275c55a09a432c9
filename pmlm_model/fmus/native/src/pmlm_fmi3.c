/*
 * pmlm_fmi3: the FMI 3.0 binary of the PMLM FMI 3.0 FMUs (pmlm_model/fmus/native),
 * Model Exchange and co-simulation.
 *
 * It runs a pythonfmu3 0.3.4 ``Fmi3SlaveBase`` subclass (the FMU's resources/slavemodule.txt
 * names its module) and forwards each fmi3 call to it with the method names and arguments
 * of pythonfmu3's own C++ wrapper (get_float64(vrs), set_float64(vrs, values), do_step(t, h),
 * get_continuous_state_derivatives(), update_discrete_states(), _get_fmu_state(), ...),
 * which it replaces on x86_64-linux. It is src/pmlm_fmi2.c adapted to FMI 3.0 (the Python
 * finder, the path decoder and the Python API table are copies of that file's), with
 * these differences from pythonfmu3's wrapper:
 *
 * - No Python symbol is linked: the Python C API (stable ABI, CPython 3.10+) is looked
 *   up when the first instance is made, from the first of (see find_python):
 *     1. an interpreter already in the process (fmpy, libcosimpy, any Python host),
 *     2. PMLM_LIBPYTHON (a libpython3.X.so) or PMLM_PYTHON (an interpreter),
 *     3. the interpreter the FMU was built with (resources/pmlm_python.txt), if present,
 *     4. python3 (then python) on PATH, asked for its shared library,
 *     5. the dynamic loader's search path (libpython3.14.so.1.0 ... libpython3.10.so.1.0).
 *   A libpython found in 2-5 is loaded RTLD_GLOBAL and initialised once (no signal
 *   handlers, home set to that interpreter's prefix), and never finalised.
 * - resourcePath may be an absolute path (FMI 3.0) or a file: URI (file:///p, file:/p,
 *   file://localhost/p, percent-encoded UTF-8), see resource_path; any bytes in a name.
 * - Messages of status fmi3Error and fmi3Fatal reach the logger whatever loggingOn and
 *   the categories say; the others follow fmi3SetDebugLogging.
 * - A Python exception returns fmi3Error with its text, and the instance stays usable
 *   (fmi3SetFMUState, fmi3Reset, fmi3FreeInstance after an error).
 * - fmi3EnterInitializationMode passes startTime to the slave (setup_experiment(startTime),
 *   then enter_initialization_mode()).
 * - A function the slave cannot serve (Float32, Int8 ... UInt32, Binary, Clock values,
 *   clocks, directional and adjoint derivatives, configuration mode, scheduled execution,
 *   variable dependencies; fmi3GetOutputDerivatives without get_output_derivatives) is
 *   fmi3Error with the logged message "FMI function not supported by this FMU: ...".
 * - Plain C, no C++ runtime, no static destructors: nothing runs at process exit.
 *
 * Build: python -m pmlm_model.fmus.native.build_wrapper --wrapper fmi3 (zig cc, glibc 2.17).
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#define EXPORT __declspec(dllexport)
#else
#include <dlfcn.h>
#include <pthread.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#define EXPORT __attribute__((visibility("default")))
extern char **environ;
#endif


/* ---- FMI 3.0 types (fmi3PlatformTypes.h, fmi3FunctionTypes.h) ---------------------- */

#include <stdbool.h>
#include <stdint.h>

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef float fmi3Float32;
typedef double fmi3Float64;
typedef int8_t fmi3Int8;
typedef uint8_t fmi3UInt8;
typedef int16_t fmi3Int16;
typedef uint16_t fmi3UInt16;
typedef int32_t fmi3Int32;
typedef uint32_t fmi3UInt32;
typedef int64_t fmi3Int64;
typedef uint64_t fmi3UInt64;
typedef bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char *fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte *fmi3Binary;
typedef bool fmi3Clock;

typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum { fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete,
               fmi3Dependent } fmi3DependencyKind;
typedef enum { fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged
} fmi3IntervalQualifier;

typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String,
                                       fmi3String);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean *, fmi3Float64 *);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

/* ---- the Python C API, by pointer (stable ABI functions only) ---------------------- */

typedef struct _object PyObject;
typedef ptrdiff_t Py_ssize_t;
typedef int PyGILState_STATE;
typedef struct _ts PyThreadState;

static struct {
    int (*Py_IsInitialized)(void);
    void (*Py_InitializeEx)(int);
    PyThreadState *(*PyEval_SaveThread)(void);
    PyGILState_STATE (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(PyGILState_STATE);
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
    PyObject *(*PyImport_ImportModule)(const char *);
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
    PyObject *(*PyDict_New)(void);
    PyObject *(*PyDict_GetItemString)(PyObject *, const char *);
    PyObject *(*PyErr_Occurred)(void);
    void (*PyErr_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_NormalizeException)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_Clear)(void);
    /* optional: used when this binary starts the interpreter itself */
    void (*Py_SetPythonHome)(const wchar_t *);
    wchar_t *(*Py_DecodeLocale)(const char *, size_t *);
} P;

#define PY_REQUIRED                                                                   \
    X(Py_IsInitialized) X(Py_InitializeEx) X(PyEval_SaveThread) X(PyGILState_Ensure)  \
    X(PyGILState_Release) X(Py_IncRef) X(Py_DecRef) X(PyImport_ImportModule)          \
    X(PyObject_GetAttrString) X(PyObject_CallObject) X(PyTuple_New) X(PyTuple_SetItem) \
    X(PyTuple_GetItem) X(PyTuple_Size) X(PyBytes_FromStringAndSize) X(PyBytes_AsString) \
    X(PyBytes_Size) X(PyUnicode_FromString) X(PyUnicode_DecodeFSDefault)              \
    X(PyUnicode_AsUTF8String) X(PyLong_FromLong) X(PyLong_AsLong) X(PyFloat_FromDouble) \
    X(PyObject_IsTrue) X(PyObject_Repr) X(PyDict_New) X(PyDict_GetItemString)         \
    X(PyErr_Occurred) X(PyErr_Fetch) X(PyErr_NormalizeException) X(PyErr_Clear)         \
    X(PyList_New) X(PyList_SetItem) X(PySequence_GetItem) X(PyObject_Size)              \
    X(PyLong_FromUnsignedLong) X(PyFloat_AsDouble) X(PyObject_GetAttr)                  \
    X(PyUnicode_InternFromString)

/* The Python half of the wrapper: finds the slave class, converts values, drains and
 * filters the slave's log queue. Run once per process (per loaded copy of this binary). */
/* The Python half of the wrapper: finds the slave class, converts values, drains and
 * filters the slave's log queue. Run once per process (per loaded copy of this binary). */
static const char ADAPTER[] =
    "import array, importlib, os, sys\n"
    "\n"
    "_BASES = ('Fmi3SlaveBase', 'Fmi3Slave')\n"
    "_KIND = {0: 'ModelExchange', 1: 'CoSimulation'}\n"
    "\n"
    "def _slave_class(resources):\n"
    "    with open(os.path.join(resources, 'slavemodule.txt'), encoding='utf-8') as f:\n"
    "        name = f.readline().strip()\n"
    "    if resources not in sys.path:\n"
    "        sys.path.insert(0, resources)\n"
    "    mod = importlib.import_module(name)\n"
    "    best, key = None, (0, 0)\n"
    "    for obj in list(vars(mod).values()):\n"
    "        if not isinstance(obj, type):\n"
    "            continue\n"
    "        names = [c.__name__ for c in obj.__mro__]\n"
    "        d = max((i for i, n in enumerate(names) if n in _BASES), default=0)\n"
    "        k = (int(obj.__module__ == mod.__name__), d)\n"
    "        if d > 0 and k > key:\n"
    "            best, key = obj, k\n"
    "    if best is None:\n"
    "        raise ImportError(f'module {name} (resources/slavemodule.txt) defines no '\n"
    "                          'Fmi3SlaveBase subclass')\n"
    "    return best\n"
    "\n"
    "def _floats(v):\n"
    "    return array.array('d', [float(x) for x in v]).tobytes()\n"
    "\n"
    "class Instance:\n"
    "    def __init__(self, name, resources, visible, kind):\n"
    "        self.kwargs = dict(instance_name=name, resources=resources, logger=0,\n"
    "                           visible=bool(visible))\n"
    "        self.cls = _slave_class(resources)\n"
    "        need = _KIND[kind]\n"
    "        if need not in [c.__name__ for c in self.cls.__mro__]:\n"
    "            raise TypeError(f'{self.cls.__name__} is not a {need} slave (no {need} in its '\n"
    "                            'bases): this FMU does not support that interface type')\n"
    "        self.logging_on, self.categories = False, ()\n"
    "        self.slave = self.cls(**self.kwargs)\n"
    "\n"
    "    def reset(self):\n"
    "        self.slave = None\n"
    "        self.slave = self.cls(**self.kwargs)\n"
    "\n"
    "    def set_logging(self, on, categories):\n"
    "        self.logging_on = bool(on)\n"
    "        self.categories = tuple(c.decode('utf-8', 'replace') for c in categories)\n"
    "\n"
    "    def drain(self):\n"
    "        s = self.slave\n"
    "        q = getattr(s, 'log_queue', None) if s is not None else None\n"
    "        if not q:\n"
    "            return ()\n"
    "        out = []\n"
    "        for m in list(q):\n"
    "            status = int(m.status)\n"
    "            cat = m.category\n"
    "            if status >= 3 or (self.logging_on and (not self.categories\n"
    "                                                    or cat in self.categories)):\n"
    "                out.append((status, b'' if cat is None else str(cat).encode(),\n"
    "                            str(m.msg).encode('utf-8', 'replace')))\n"
    "        del q[:]\n"
    "        return tuple(out)\n"
    "\n"
    "    def enter(self, tol_defined, tol, start, stop_defined, stop):\n"
    "        self.slave.setup_experiment(start)\n"
    "        self.slave.enter_initialization_mode()\n"
    "\n"
    "    def exit(self):\n"
    "        self.slave.exit_initialization_mode()\n"
    "\n"
    "    def terminate(self):\n"
    "        self.slave.terminate()\n"
    "\n"
    "    def get_int32(self, vr):\n"
    "        v = self.slave.get_int32(list(array.array('I', vr)))\n"
    "        return array.array('i', [int(x) for x in v]).tobytes()\n"
    "\n"
    "    def get_int64(self, vr):\n"
    "        v = self.slave.get_int64(list(array.array('I', vr)))\n"
    "        return array.array('q', [int(x) for x in v]).tobytes()\n"
    "\n"
    "    def get_uint64(self, vr):\n"
    "        v = self.slave.get_uint64(list(array.array('I', vr)))\n"
    "        return array.array('Q', [int(getattr(x, 'value', x)) for x in v]).tobytes()\n"
    "\n"
    "    def get_boolean(self, vr):\n"
    "        v = self.slave.get_boolean(list(array.array('I', vr)))\n"
    "        return bytes(1 if x else 0 for x in v)\n"
    "\n"
    "    def get_string(self, vr):\n"
    "        v = self.slave.get_string(list(array.array('I', vr)))\n"
    "        return tuple(str(x).encode('utf-8', 'surrogateescape') for x in v)\n"
    "\n"
    "    def set_int32(self, vr, values):\n"
    "        self.slave.set_int32(list(array.array('I', vr)), list(array.array('i', values)))\n"
    "\n"
    "    def set_int64(self, vr, values):\n"
    "        self.slave.set_int64(list(array.array('I', vr)), list(array.array('q', values)))\n"
    "\n"
    "    def set_uint64(self, vr, values):\n"
    "        self.slave.set_uint64(list(array.array('I', vr)), list(array.array('Q', values)))\n"
    "\n"
    "    def set_boolean(self, vr, values):\n"
    "        self.slave.set_boolean(list(array.array('I', vr)), [x != 0 for x in values])\n"
    "\n"
    "    def set_string(self, vr, values):\n"
    "        self.slave.set_string(list(array.array('I', vr)),\n"
    "                              [v.decode('utf-8', 'surrogateescape') for v in values])\n"
    "\n"
    "    def n_states(self):\n"
    "        return int(self.slave.get_number_of_continuous_states())\n"
    "\n"
    "    def n_indicators(self):\n"
    "        return int(self.slave.get_number_of_event_indicators())\n"
    "\n"
    "    def nominals(self, n):\n"
    "        return _floats(self.slave.get_nominals_of_continuous_states(n))\n"
    "\n"
    "    def indicators(self):\n"
    "        return _floats(self.slave.get_event_indicators())\n"
    "\n"
    "    def update(self):\n"
    "        r = self.slave.update_discrete_states()\n"
    "\n"
    "        def flag(*names):\n"
    "            for n in names:\n"
    "                if hasattr(r, n):\n"
    "                    return bool(getattr(r, n))\n"
    "            return False\n"
    "        defined = flag('nextEventTimeDefined')\n"
    "        return (flag('discreteStatesNeedUpdate', 'discreteStateNeedsUpdate'),\n"
    "                flag('terminateSimulation'),\n"
    "                flag('nominalsOfContinuousStatesChanged', 'nominalContinuousStatesChanged'),\n"
    "                flag('valuesOfContinuousStatesChanged'), defined,\n"
    "                float(r.nextEventTime) if defined else 0.0)\n"
    "\n"
    "    def step(self, t, h):\n"
    "        r = self.slave.do_step(t, h)\n"
    "        if hasattr(r, 'status'):\n"
    "            status = int(r.status)\n"
    "        else:\n"
    "            status = 0 if r else 2\n"
    "        return (status, bool(getattr(r, 'eventHandlingNeeded', False)),\n"
    "                bool(getattr(r, 'terminateSimulation', False)),\n"
    "                bool(getattr(r, 'earlyReturn', False)))\n"
    "\n"
    "    def get_state(self):\n"
    "        return (self.slave._get_fmu_state(),)\n"
    "\n"
    "    def set_state(self, state):\n"
    "        self.slave._set_fmu_state(state[0])\n"
    "\n"
    "    def state_to_bytes(self, state):\n"
    "        return bytes(self.cls._fmu_state_to_bytes(state[0]))\n"
    "\n"
    "    def state_from_bytes(self, data):\n"
    "        return (self.cls._fmu_state_from_bytes(data),)\n";

/* ---- process-wide state ------------------------------------------------------------- */

#ifdef _WIN32
static INIT_ONCE g_once = INIT_ONCE_STATIC_INIT;
static CRITICAL_SECTION g_lock;
static void lock(void) { EnterCriticalSection(&g_lock); }
static void unlock(void) { LeaveCriticalSection(&g_lock); }
static BOOL CALLBACK init_lock(PINIT_ONCE o, PVOID p, PVOID *c) {
    (void)o; (void)p; (void)c;
    InitializeCriticalSection(&g_lock);
    return TRUE;
}
#else
static pthread_mutex_t g_lock = PTHREAD_MUTEX_INITIALIZER;
static void lock(void) { pthread_mutex_lock(&g_lock); }
static void unlock(void) { pthread_mutex_unlock(&g_lock); }
#endif

static int g_python_ready = 0;       /* P filled and an interpreter initialised */
static char g_python_from[1200];     /* where the interpreter came from (for messages) */
static PyObject *g_instance_class;   /* adapter Instance (a new reference, never freed) */
static PyObject *g_log_queue;        /* the interned name "log_queue" (never freed) */
static wchar_t *g_home;              /* Py_SetPythonHome keeps the pointer: never freed */

/* ---- text helpers ----------------------------------------------------------------- */

typedef struct {
    char *s;
    size_t n, cap;
} Buf;

static void buf_add(Buf *b, const char *text) {
    size_t k = strlen(text);
    if (b->n + k + 1 > b->cap) {
        size_t cap = (b->n + k + 1) * 2;
        char *s = (char *)realloc(b->s, cap);
        if (!s) return;
        b->s = s;
        b->cap = cap;
    }
    memcpy(b->s + b->n, text, k + 1);
    b->n += k;
}

static void buf_addf(Buf *b, const char *fmt, ...) {
    char tmp[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    buf_add(b, tmp);
}

static char *dup_str(const char *s) {
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

/* FMI 3.0's logMessage takes the message as it is (no printf format, no instance name). */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Logger;

static void log_to(const Logger *lg, fmi3Status status, const char *category,
                   const char *message) {
    if (!lg || !lg->log) return;
    lg->log(lg->env, status, category ? category : "", message ? message : "");
}

/* ---- resourcePath -> a local path -------------------------------------------- */

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The directory named by a file URI: file:///p, file:/p or file://localhost/p (scheme and
 * host case-insensitive), each %XX decoded to its byte (UTF-8 names stay UTF-8 bytes).
 * A plain absolute path (not a URI; some importers pass one) is taken as it is.
 * Returns a malloc'd path or NULL with *why set. */
static char *resource_path(const char *uri, const char **why) {
    if (!uri || !*uri) {
        *why = "resourcePath is empty";
        return NULL;
    }
    const char *p;
    int decode = 1;
    if (strncmp(uri, "file:", 5) == 0 || strncmp(uri, "FILE:", 5) == 0 ||
        (strlen(uri) > 5 && (uri[0] | 32) == 'f' && (uri[1] | 32) == 'i' &&
         (uri[2] | 32) == 'l' && (uri[3] | 32) == 'e' && uri[4] == ':')) {
        p = uri + 5;
        if (p[0] == '/' && p[1] == '/') {
            const char *host = p + 2;
            const char *slash = strchr(host, '/');
            if (!slash) {
                *why = "resourcePath file://HOST has no path";
                return NULL;
            }
            size_t hl = (size_t)(slash - host);
            if (!(hl == 0 || (hl == 9 && strncasecmp(host, "localhost", 9) == 0))) {
                *why = "resourcePath names a remote host (only file:///, file:/ "
                       "and file://localhost/ are local)";
                return NULL;
            }
            p = slash;
        } else if (p[0] != '/') {
            *why = "resourcePath is a relative file: URI";
            return NULL;
        }
    } else if (uri[0] == '/'
#ifdef _WIN32
               || (uri[0] && uri[1] == ':') || uri[0] == '\\'
#endif
    ) {
        p = uri;
        decode = 0;
    } else {
        *why = "resourcePath is neither a file: URI nor an absolute path";
        return NULL;
    }
    size_t n = strlen(p);
    char *out = (char *)malloc(n + 1);
    if (!out) {
        *why = "out of memory";
        return NULL;
    }
    size_t j = 0;
    for (size_t i = 0; i < n; ++i) {
        if (decode && p[i] == '%') {
            int hi = i + 1 < n ? hexval(p[i + 1]) : -1;
            int lo = i + 2 < n ? hexval(p[i + 2]) : -1;
            if (hi < 0 || lo < 0 || (hi == 0 && lo == 0)) {
                free(out);
                *why = "resourcePath has an invalid %-escape";
                return NULL;
            }
            out[j++] = (char)(hi * 16 + lo);
            i += 2;
        } else {
            out[j++] = p[i];
        }
    }
    out[j] = 0;
#ifdef _WIN32
    /* file:///C:/dir -> C:/dir */
    if (decode && out[0] == '/' && out[1] && out[2] == ':') memmove(out, out + 1, j--);
#endif
    while (j > 1 && out[j - 1] == '/') out[--j] = 0;
    return out;
}

/* ---- finding Python ------------------------------------------------------------------ */

#ifndef _WIN32
typedef void *Lib;
static void *sym(Lib lib, const char *name) { return dlsym(lib, name); }
static Lib open_lib(const char *path, Buf *tried) {
    Lib h = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
    if (!h) buf_addf(tried, "  %s: %s\n", path, dlerror());
    return h;
}
#else
typedef HMODULE Lib;
static void *sym(Lib lib, const char *name) { return (void *)GetProcAddress(lib, name); }
static Lib open_lib(const char *path, Buf *tried) {
    Lib h = LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!h) buf_addf(tried, "  %s: LoadLibrary error %lu\n", path, GetLastError());
    return h;
}
#endif

static int bind_api(Lib lib, Buf *tried, const char *what) {
#define X(name)                                                                 \
    *(void **)&P.name = sym(lib, #name);                                        \
    if (!P.name) {                                                              \
        buf_addf(tried, "  %s: has no %s (not CPython 3.10+?)\n", what, #name); \
        return 0;                                                               \
    }
    PY_REQUIRED
#undef X
    *(void **)&P.Py_SetPythonHome = sym(lib, "Py_SetPythonHome");
    *(void **)&P.Py_DecodeLocale = sym(lib, "Py_DecodeLocale");
    /* 3.10+: the stable ABI gained Py_Version in 3.11; PyImport_... exist in all. The
     * 3.10 check is done after initialisation (sys.version_info). */
    return 1;
}

static int file_exists(const char *path) {
#ifdef _WIN32
    return GetFileAttributesA(path) != INVALID_FILE_ATTRIBUTES;
#else
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
#endif
}

#ifndef _WIN32
/* Ask an interpreter for its shared library and prefix: lines "lib=<path>" (candidates,
 * best first) and "home=<base_prefix>". Returns the malloc'd output or NULL. */
static const char ASK[] =
    "import os, sys, sysconfig as s\n"
    "v = s.get_config_var\n"
    "print('version=%d.%d' % sys.version_info[:2])\n"
    "names = [v('INSTSONAME'), v('LDLIBRARY')] if os.name != 'nt' else "
    "['python3%d.dll' % sys.version_info[1], 'python3.dll']\n"
    "dirs = [v('LIBDIR'), os.path.join(v('LIBDIR') or '', v('MULTIARCH') or ''), "
    "sys.base_prefix, os.path.dirname(sys._base_executable)]\n"
    "for d in dirs:\n"
    "    for n in names:\n"
    "        if d and n and (n.endswith('.dll') or '.so' in n):\n"
    "            print('lib=' + os.path.join(d, n))\n"
    "print('home=' + sys.base_prefix)\n";

static char *ask_interpreter(const char *exe, Buf *tried) {
    int fd[2];
    if (pipe(fd) != 0) return NULL;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", 0, 0);
    char *argv[] = {(char *)exe, (char *)"-I", (char *)"-c", (char *)ASK, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        buf_addf(tried, "  %s: cannot run it (%s)\n", exe, strerror(rc));
        return NULL;
    }
    Buf out = {0};
    char chunk[512];
    ssize_t k;
    while ((k = read(fd[0], chunk, sizeof chunk - 1)) > 0) {
        chunk[k] = 0;
        buf_add(&out, chunk);
    }
    close(fd[0]);
    int st = 0;
    waitpid(pid, &st, 0);
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0 || !out.s) {
        buf_addf(tried, "  %s: did not answer (not a Python 3 interpreter?)\n", exe);
        free(out.s);
        return NULL;
    }
    return out.s;
}
#else
static char *ask_interpreter(const char *exe, Buf *tried) {
    buf_addf(tried, "  %s: asking an interpreter is not implemented on Windows; set "
             "PMLM_LIBPYTHON to its python3.dll\n", exe);
    return NULL;
}
#endif

/* Load the library and bind the API; on success remember the home to set. */
static int try_lib(const char *path, const char *home, const char *origin, Buf *tried) {
    Lib h = open_lib(path, tried);
    if (!h) return 0;
    char what[1100];
    snprintf(what, sizeof what, "%s (%s)", path, origin);
    if (!bind_api(h, tried, what)) return 0;
    snprintf(g_python_from, sizeof g_python_from, "%s, from %s", path, origin);
    if (home && *home && P.Py_DecodeLocale && !P.Py_IsInitialized()) {
        g_home = P.Py_DecodeLocale(home, NULL);
    }
    return 1;
}

static int try_interpreter(const char *exe, const char *origin, Buf *tried) {
    char *ans = ask_interpreter(exe, tried);
    if (!ans) return 0;
    char home[1024] = "", version[32] = "";
    for (char *ln = ans; ln && *ln;) {
        char *nl = strchr(ln, '\n');
        if (nl) *nl = 0;
        if (strncmp(ln, "home=", 5) == 0) snprintf(home, sizeof home, "%s", ln + 5);
        if (strncmp(ln, "version=", 8) == 0) snprintf(version, sizeof version, "%s", ln + 8);
        if (nl) *nl = '\n';
        ln = nl ? nl + 1 : NULL;
    }
    int minor = strncmp(version, "3.", 2) == 0 ? atoi(version + 2) : 0;
    if (minor < 10) {
        buf_addf(tried, "  %s: Python %s (3.10+ needed)\n", exe, version);
        free(ans);
        return 0;
    }
    int ok = 0, any = 0;
    char org[1100];
    snprintf(org, sizeof org, "%s %s", origin, exe);
    for (char *ln = ans; !ok && ln && *ln;) {
        char *nl = strchr(ln, '\n');
        if (nl) *nl = 0;
        if (strncmp(ln, "lib=", 4) == 0 && file_exists(ln + 4)) {
            any = 1;
            ok = try_lib(ln + 4, home, org, tried);
        }
        ln = nl ? nl + 1 : NULL;
    }
    if (!ok && !any)
        buf_addf(tried, "  %s: Python %s has no shared library (libpython)\n", exe, version);
    free(ans);
    return ok;
}

static int read_hint(const char *resources, char *exe, size_t en, char *lib, size_t ln,
                     char *home, size_t hn) {
    char path[4200];
    snprintf(path, sizeof path, "%s/pmlm_python.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    char line[1200];
    exe[0] = lib[0] = home[0] = 0;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (strncmp(line, "executable=", 11) == 0) snprintf(exe, en, "%s", line + 11);
        if (strncmp(line, "libpython=", 10) == 0) snprintf(lib, ln, "%s", line + 10);
        if (strncmp(line, "home=", 5) == 0) snprintf(home, hn, "%s", line + 5);
    }
    fclose(f);
    return 1;
}

static int find_on_path(const char *name, char *out, size_t n) {
#ifdef _WIN32
    (void)name; (void)out; (void)n;
    return 0;
#else
    const char *path = getenv("PATH");
    char def[1024];
    if (!path || !*path) {
        size_t k = confstr(_CS_PATH, def, sizeof def);
        path = k > 0 && k <= sizeof def ? def : "/usr/bin:/bin";
    }
    const char *p = path;
    while (*p) {
        const char *e = strchr(p, ':');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len > 0) {
            snprintf(out, n, "%.*s/%s", (int)len, p, name);
            if (access(out, X_OK) == 0) return 1;
        }
        p += len + (e ? 1 : 0);
        if (!e) break;
    }
    return 0;
#endif
}

/* Fill P from the first Python found (see the top of this file); 0 and *tried if none. */
static int find_python(const char *resources, Buf *tried) {
#ifndef _WIN32
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        if (bind_api(RTLD_DEFAULT, tried, "the interpreter in this process")) {
            snprintf(g_python_from, sizeof g_python_from, "the interpreter in this process");
            return 1;
        }
    }
    buf_add(tried, "  no Python in this process\n");
#else
    static const char *dlls[] = {"python3.dll", "python314.dll", "python313.dll",
                                 "python312.dll", "python311.dll", "python310.dll"};
    for (size_t i = 0; i < sizeof dlls / sizeof *dlls; ++i) {
        HMODULE h = GetModuleHandleA(dlls[i]);
        if (h && bind_api(h, tried, dlls[i])) {
            snprintf(g_python_from, sizeof g_python_from, "the interpreter in this process");
            return 1;
        }
    }
    buf_add(tried, "  no Python in this process\n");
#endif
    const char *env = getenv("PMLM_LIBPYTHON");
    if (env && *env) {
        if (try_lib(env, getenv("PYTHONHOME"), "PMLM_LIBPYTHON", tried)) return 1;
    } else {
        buf_add(tried, "  PMLM_LIBPYTHON: not set\n");
    }
    env = getenv("PMLM_PYTHON");
    if (env && *env) {
        if (try_interpreter(env, "PMLM_PYTHON", tried)) return 1;
    } else {
        buf_add(tried, "  PMLM_PYTHON: not set\n");
    }
    char exe[1200], lib[1200], home[1200];
    if (resources && read_hint(resources, exe, sizeof exe, lib, sizeof lib, home, sizeof home)) {
        if (lib[0] && file_exists(lib)) {
            if (try_lib(lib, home, "the interpreter the FMU was built with", tried)) return 1;
        } else if (exe[0]) {
            buf_addf(tried, "  %s (the FMU was built with it): not on this machine\n",
                     lib[0] ? lib : exe);
        }
    }
    static const char *names[] = {"python3", "python"};
    for (size_t i = 0; i < sizeof names / sizeof *names; ++i) {
        char found[4200];
        if (find_on_path(names[i], found, sizeof found)) {
            if (try_interpreter(found, "PATH:", tried)) return 1;
        } else {
            buf_addf(tried, "  %s: not on PATH\n", names[i]);
        }
    }
#ifndef _WIN32
    static const char *sonames[] = {"libpython3.14.so.1.0", "libpython3.13.so.1.0",
                                    "libpython3.12.so.1.0", "libpython3.11.so.1.0",
                                    "libpython3.10.so.1.0", "libpython3.so"};
    for (size_t i = 0; i < sizeof sonames / sizeof *sonames; ++i) {
        Lib h = dlopen(sonames[i], RTLD_NOW | RTLD_GLOBAL);
        if (!h) continue;
        if (try_lib(sonames[i], getenv("PYTHONHOME"), "the loader's search path", tried))
            return 1;
    }
    buf_add(tried, "  libpython3.1x.so.1.0 on the loader's search path: none\n");
#endif
    return 0;
}

/* Run the adapter source once; keep its Instance class. GIL held. */
static int load_adapter(Buf *err) {
    PyObject *builtins = P.PyImport_ImportModule("builtins");
    PyObject *exec = builtins ? P.PyObject_GetAttrString(builtins, "exec") : NULL;
    PyObject *ns = P.PyDict_New();
    PyObject *src = P.PyUnicode_FromString(ADAPTER);
    PyObject *args = P.PyTuple_New(2);
    PyObject *r = NULL;
    if (exec && ns && src && args) {
        P.PyTuple_SetItem(args, 0, src);
        src = NULL;
        P.Py_IncRef(ns);
        P.PyTuple_SetItem(args, 1, ns);
        r = P.PyObject_CallObject(exec, args);
    }
    if (r) {
        g_instance_class = P.PyDict_GetItemString(ns, "Instance");
        if (g_instance_class) P.Py_IncRef(g_instance_class);
        g_log_queue = P.PyUnicode_InternFromString("log_queue");
    }
    if (!g_instance_class || !g_log_queue)
        buf_add(err, "the wrapper's Python adapter failed to load");
    if (P.PyErr_Occurred()) P.PyErr_Clear();
    if (r) P.Py_DecRef(r);
    if (src) P.Py_DecRef(src);
    if (args) P.Py_DecRef(args);
    if (ns) P.Py_DecRef(ns);
    if (exec) P.Py_DecRef(exec);
    if (builtins) P.Py_DecRef(builtins);
    return g_instance_class && g_log_queue;
}

/* Make sure Python is found, initialised and the adapter loaded (once per process). */
static int ensure_python(const char *resources, Buf *err) {
#ifdef _WIN32
    InitOnceExecuteOnce(&g_once, init_lock, NULL, NULL);
#endif
    lock();
    if (g_python_ready) {
        unlock();
        return 1;
    }
    Buf tried = {0};
    if (!find_python(resources, &tried)) {
        buf_add(err, "no Python 3.10+ with a shared library found. Tried, in this order:\n");
        buf_add(err, tried.s ? tried.s : "");
        buf_add(err, "Set PMLM_PYTHON to a Python 3.10+ interpreter built with a shared "
                     "library (or PMLM_LIBPYTHON to its libpython3.X.so.1.0 / python3.dll), "
                     "or put such a python3 on PATH (Debian/Ubuntu: apt install python3 "
                     "libpython3-dev). No Python package needs to be installed in it.");
        free(tried.s);
        unlock();
        return 0;
    }
    free(tried.s);
    if (!P.Py_IsInitialized()) {
        if (g_home && P.Py_SetPythonHome) P.Py_SetPythonHome(g_home);
        P.Py_InitializeEx(0);
        if (!P.Py_IsInitialized()) {
            buf_addf(err, "Python (%s) failed to initialise", g_python_from);
            unlock();
            return 0;
        }
        P.PyEval_SaveThread(); /* release the GIL: every call takes it with GILState */
    }
    PyGILState_STATE gs = P.PyGILState_Ensure();
    int ok = load_adapter(err);
    P.PyGILState_Release(gs);
    if (!ok) buf_addf(err, " (Python: %s)", g_python_from);
    g_python_ready = ok;
    unlock();
    return ok;
}

/* ---- the instance ------------------------------------------------------------------ */

/* The slave methods of the per-step calls, looked up once per slave object (the output
 * derivative one is optional: looked up again while missing). */
enum { M_GET_F64, M_SET_F64, M_SET_TIME, M_GET_X, M_SET_X, M_GET_DX, M_GET_DER, N_HOT };
static const char *const HOT[N_HOT] = {"get_float64", "set_float64", "set_time",
                                       "get_continuous_states", "set_continuous_states",
                                       "get_continuous_state_derivatives",
                                       "get_output_derivatives"};

enum { KIND_ME = 0, KIND_CS = 1 };

typedef struct {
    char *name;
    Logger lg;
    int kind;
    PyObject *inst;    /* adapter Instance */
    PyObject *strings; /* the last fmi3GetString result (keeps the bytes alive) */
    /* inst.slave and its bound HOT methods (new references; NULL: not looked up yet).
     * Only fmi3Reset replaces inst.slave: it drops them (drop_slave). */
    PyObject *slave;
    PyObject *hot[N_HOT];
} Comp;

/* inst.slave (borrowed from the cache), or NULL with the exception set. GIL held. */
static PyObject *the_slave(Comp *c) {
    if (!c->slave) c->slave = P.PyObject_GetAttrString(c->inst, "slave");
    return c->slave;
}

/* The slave's bound method HOT[m] (a new reference, cached), or NULL with the exception
 * set. GIL held. */
static PyObject *hot_method(Comp *c, int m) {
    if (!c->hot[m]) {
        PyObject *slave = the_slave(c);
        c->hot[m] = slave ? P.PyObject_GetAttrString(slave, HOT[m]) : NULL;
    }
    if (c->hot[m]) P.Py_IncRef(c->hot[m]);
    return c->hot[m];
}

static void drop_slave(Comp *c) {
    for (int m = 0; m < N_HOT; ++m) {
        if (c->hot[m]) P.Py_DecRef(c->hot[m]);
        c->hot[m] = NULL;
    }
    if (c->slave) P.Py_DecRef(c->slave);
    c->slave = NULL;
}

static const char *category_of(fmi3Status s) {
    return s == fmi3Fatal ? "logStatusFatal" : s == fmi3Error ? "logStatusError" : "logAll";
}

static void log_error(Comp *c, fmi3Status s, const char *msg) {
    log_to(&c->lg, s, category_of(s), msg);
}

/* Forward the slave's queued messages (already filtered by the adapter). GIL held. */
static void forward_logs(Comp *c) {
    /* the common case, nothing queued: no Python call */
    PyObject *slave = the_slave(c);
    PyObject *q = slave ? P.PyObject_GetAttr(slave, g_log_queue) : NULL;
    Py_ssize_t queued = q ? P.PyObject_Size(q) : -1;
    if (q) P.Py_DecRef(q);
    if (queued == 0) return;
    P.PyErr_Clear();
    PyObject *fn = P.PyObject_GetAttrString(c->inst, "drain");
    PyObject *msgs = fn ? P.PyObject_CallObject(fn, NULL) : NULL;
    if (fn) P.Py_DecRef(fn);
    if (!msgs) {
        P.PyErr_Clear();
        return;
    }
    Py_ssize_t n = P.PyTuple_Size(msgs);
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *m = P.PyTuple_GetItem(msgs, i);
        PyObject *st = P.PyTuple_GetItem(m, 0), *cat = P.PyTuple_GetItem(m, 1),
                 *text = P.PyTuple_GetItem(m, 2);
        long status = P.PyLong_AsLong(st);
        const char *cs = P.PyBytes_AsString(cat);
        P.PyErr_Clear();
        const char *ts = P.PyBytes_AsString(text);
        if (ts) log_to(&c->lg, (fmi3Status)(status < 0 || status > 4 ? 3 : status), cs, ts);
        P.PyErr_Clear();
    }
    P.Py_DecRef(msgs);
}

/* The pending Python exception as text: "Python exception in WHAT: repr(value)".
 * Clears it. GIL held. */
static void exception_text(const char *what, Buf *out) {
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    P.PyErr_Fetch(&type, &value, &tb);
    if (type) P.PyErr_NormalizeException(&type, &value, &tb); /* a C API error: its class */
    buf_addf(out, "Python exception in %s: ", what);
    PyObject *shown = value ? value : type;
    if (shown) {
        PyObject *r = P.PyObject_Repr(shown);
        PyObject *b = r ? P.PyUnicode_AsUTF8String(r) : NULL;
        const char *s = b ? P.PyBytes_AsString(b) : NULL;
        buf_add(out, s ? s : "(unprintable exception)");
        if (b) P.Py_DecRef(b);
        if (r) P.Py_DecRef(r);
    } else {
        buf_add(out, "NULL result without an exception set");
    }
    P.PyErr_Clear();
    if (type) P.Py_DecRef(type);
    if (value) P.Py_DecRef(value);
    if (tb) P.Py_DecRef(tb);
}

/* Log the pending Python exception of WHAT as fmi3Error ("Python exception in WHAT:
 * repr"), after the slave's own queued messages. Clears it. GIL held. */
static void log_exception(Comp *c, const char *what) {
    Buf msg = {0};
    exception_text(what, &msg);
    forward_logs(c);
    log_error(c, fmi3Error, msg.s ? msg.s : "Python exception");
    free(msg.s);
}

/* FN(*ARGS): ARGS a tuple (stolen; NULL: no arguments), FN a new reference (released;
 * NULL: its lookup failed, the exception is set). Returns the new result, or NULL after
 * log_exception. Forwards the slave's messages on success too. GIL held. */
static PyObject *invoke(Comp *c, PyObject *fn, const char *what, PyObject *args) {
    PyObject *r = fn ? P.PyObject_CallObject(fn, args) : NULL;
    if (fn) P.Py_DecRef(fn);
    if (args) P.Py_DecRef(args);
    if (!r) {
        log_exception(c, what);
        return NULL;
    }
    forward_logs(c);
    return r;
}

/* Call adapter method NAME with ARGS (see invoke). GIL held. */
static PyObject *call(Comp *c, const char *name, const char *what, PyObject *args) {
    return invoke(c, P.PyObject_GetAttrString(c->inst, name), what, args);
}

/* Call the slave's method HOT[m] with ARGS (see invoke). GIL held. */
static PyObject *slave_call(Comp *c, int m, const char *what, PyObject *args) {
    return invoke(c, hot_method(c, m), what, args);
}

static PyObject *tuple_of(int n, ...) {
    PyObject *t = P.PyTuple_New(n);
    va_list ap;
    va_start(ap, n);
    for (int i = 0; i < n; ++i) P.PyTuple_SetItem(t, i, va_arg(ap, PyObject *));
    va_end(ap);
    return t;
}

static PyObject *bytes_of(const void *p, size_t n) {
    return P.PyBytes_FromStringAndSize((const char *)p, (Py_ssize_t)n);
}

/* call(), returning fmi3OK or fmi3Error and dropping the result */
static fmi3Status call_status(Comp *c, const char *name, const char *what, PyObject *args) {
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, name, what, args);
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

/* A list of the value references / n Python floats / ints. GIL held. */
static PyObject *vr_list(const fmi3ValueReference vr[], size_t nvr) {
    PyObject *l = P.PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; l && i < nvr; ++i)
        P.PyList_SetItem(l, (Py_ssize_t)i, P.PyLong_FromUnsignedLong(vr[i]));
    return l;
}

static PyObject *float_list(const fmi3Float64 v[], size_t n) {
    PyObject *l = P.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; l && i < n; ++i)
        P.PyList_SetItem(l, (Py_ssize_t)i, P.PyFloat_FromDouble(v[i]));
    return l;
}

static PyObject *int_list(const fmi3Int32 v[], size_t n) {
    PyObject *l = P.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; l && i < n; ++i)
        P.PyList_SetItem(l, (Py_ssize_t)i, P.PyLong_FromLong(v[i]));
    return l;
}

/* R (a new reference, released; NULL: the call failed and is logged), a sequence of n
 * numbers, into value[]. GIL held. */
static fmi3Status float_values(Comp *c, PyObject *r, const char *what, size_t n,
                               fmi3Float64 value[]) {
    if (!r) return fmi3Error;
    fmi3Status s = fmi3Error;
    Py_ssize_t got = P.PyObject_Size(r);
    if (got == (Py_ssize_t)n) {
        s = fmi3OK;
        for (size_t i = 0; i < n; ++i) {
            PyObject *item = P.PySequence_GetItem(r, (Py_ssize_t)i);
            value[i] = item ? P.PyFloat_AsDouble(item) : 0.0;
            if (item) P.Py_DecRef(item);
        }
        if (P.PyErr_Occurred()) {
            log_exception(c, what);
            s = fmi3Error;
        }
    } else {
        P.PyErr_Clear();
        char msg[300];
        snprintf(msg, sizeof msg, "%s: the slave returned %ld values, %lu expected", what,
                 (long)got, (unsigned long)n);
        log_error(c, fmi3Error, msg);
    }
    P.Py_DecRef(r);
    return s;
}

/* adapter bytes R (released; NULL: failed, logged) of exactly n bytes into out. GIL held. */
static fmi3Status bytes_values(Comp *c, PyObject *r, const char *what, void *out, size_t n) {
    if (!r) return fmi3Error;
    fmi3Status s = fmi3Error;
    char *p = P.PyBytes_AsString(r);
    if (p && (size_t)P.PyBytes_Size(r) == n) {
        if (n) memcpy(out, p, n);
        s = fmi3OK;
    } else {
        P.PyErr_Clear();
        char msg[300];
        snprintf(msg, sizeof msg, "%s: the slave returned a different number of values than "
                 "expected", what);
        log_error(c, fmi3Error, msg);
    }
    P.Py_DecRef(r);
    return s;
}

#define COMP(x) Comp *c = (Comp *)(x); if (!c) return fmi3Error

/* The logged fmi3Error of an FMI function this FMU does not serve. */
static fmi3Status unsupported(fmi3Instance comp, const char *fn) {
    COMP(comp);
    char msg[300];
    snprintf(msg, sizeof msg, "FMI function not supported by this FMU: %s", fn);
    log_error(c, fmi3Error, msg);
    return fmi3Error;
}

/* ---- FMI 3.0 functions: instances, modes ---------------------------------------------- */

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

static fmi3Instance instantiate(int kind, fmi3String instanceName, fmi3String resourcePath,
                                fmi3Boolean visible, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    Logger lg = {env, logMessage};
    const char *why = NULL;
    char *resources = resource_path(resourcePath, &why);
    if (!resources) {
        char msg[1400];
        snprintf(msg, sizeof msg, "%s: '%s'", why, resourcePath ? resourcePath : "(null)");
        log_to(&lg, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    Buf err = {0};
    if (!ensure_python(resources, &err)) {
        log_to(&lg, fmi3Error, "logStatusError", err.s ? err.s : "no Python");
        free(err.s);
        free(resources);
        return NULL;
    }
    Comp *c = (Comp *)calloc(1, sizeof *c);
    if (!c) {
        free(resources);
        return NULL;
    }
    c->name = dup_str(instanceName ? instanceName : "");
    c->lg = lg;
    c->kind = kind;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    /* bytes -> str with surrogateescape: any instance name or path decodes */
    PyObject *args = tuple_of(4, P.PyUnicode_DecodeFSDefault(instanceName ? instanceName : ""),
                              P.PyUnicode_DecodeFSDefault(resources),
                              P.PyLong_FromLong(visible ? 1 : 0), P.PyLong_FromLong(kind));
    c->inst = P.PyObject_CallObject(g_instance_class, args);
    P.Py_DecRef(args);
    if (!c->inst) {
        Buf msg = {0};
        exception_text("[ctor] findClass / [initialize] PyObject_Call", &msg);
        buf_addf(&msg, " (resources %s; Python %s)", resources, g_python_from);
        log_error(c, fmi3Error, msg.s ? msg.s : "instantiation failed");
        free(msg.s);
        P.PyGILState_Release(gs);
        free(c->name);
        free(c);
        free(resources);
        return NULL;
    }
    PyObject *r = call(c, "set_logging", "fmi3SetDebugLogging",
                       tuple_of(2, P.PyLong_FromLong(loggingOn ? 1 : 0), P.PyTuple_New(0)));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    if (loggingOn) {
        char msg[1500];
        snprintf(msg, sizeof msg, "Python: %s", g_python_from);
        log_to(&c->lg, fmi3OK, "logAll", msg);
    }
    free(resources);
    return c;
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
    if (eventModeUsed) {
        Logger lg = {instanceEnvironment, logMessage};
        log_to(&lg, fmi3Error, "logStatusError", "eventModeUsed = true: this FMU has no "
               "event mode in co-simulation (hasEventMode is false)");
        return NULL;
    }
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
    Logger lg = {instanceEnvironment, logMessage};
    log_to(&lg, fmi3Error, "logStatusError", "FMI function not supported by this FMU: "
           "fmi3InstantiateScheduledExecution (Model Exchange and co-simulation only)");
    return NULL;
}

EXPORT void fmi3FreeInstance(fmi3Instance comp) {
    Comp *c = (Comp *)comp;
    if (!c) return;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    if (c->strings) P.Py_DecRef(c->strings);
    drop_slave(c);
    if (c->inst) P.Py_DecRef(c->inst);
    P.PyGILState_Release(gs);
    free(c->name);
    free(c);
}

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance comp, fmi3Boolean loggingOn,
                                      size_t nCategories, const fmi3String categories[]) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *cats = P.PyTuple_New((Py_ssize_t)nCategories);
    for (size_t i = 0; i < nCategories; ++i) {
        const char *s = categories && categories[i] ? categories[i] : "";
        P.PyTuple_SetItem(cats, (Py_ssize_t)i, bytes_of(s, strlen(s)));
    }
    PyObject *r = call(c, "set_logging", "fmi3SetDebugLogging",
                       tuple_of(2, P.PyLong_FromLong(loggingOn ? 1 : 0), cats));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

/* slave.setup_experiment(startTime), then slave.enter_initialization_mode() */
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance comp, fmi3Boolean toleranceDefined,
                                              fmi3Float64 tolerance, fmi3Float64 startTime,
                                              fmi3Boolean stopTimeDefined,
                                              fmi3Float64 stopTime) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *args = tuple_of(5, P.PyLong_FromLong(toleranceDefined ? 1 : 0),
                              P.PyFloat_FromDouble(tolerance), P.PyFloat_FromDouble(startTime),
                              P.PyLong_FromLong(stopTimeDefined ? 1 : 0),
                              P.PyFloat_FromDouble(stopTime));
    PyObject *r = call(c, "enter", "[enterInitializationMode] PyObject_CallMethod", args);
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance comp) {
    COMP(comp);
    return call_status(c, "exit", "[exitInitializationMode] PyObject_CallMethod", NULL);
}

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance comp) {
    COMP(comp);
    return fmi3OK;
}

EXPORT fmi3Status fmi3Terminate(fmi3Instance comp) {
    COMP(comp);
    return call_status(c, "terminate", "[terminate] PyObject_CallMethod", NULL);
}

EXPORT fmi3Status fmi3Reset(fmi3Instance comp) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    drop_slave(c); /* the adapter makes a new slave */
    P.PyGILState_Release(gs);
    return call_status(c, "reset", "[initialize] PyObject_Call", NULL);
}

EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3EnterConfigurationMode (the FMU has no structural parameter)");
}

EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    return unsupported(c, "fmi3ExitConfigurationMode (the FMU has no structural parameter)");
}

EXPORT fmi3Status fmi3EnterStepMode(fmi3Instance comp) {
    COMP(comp);
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance comp) {
    COMP(comp);
    return fmi3OK;
}

/* ---- values ------------------------------------------------------------------------ */

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance comp, const fmi3ValueReference vr[], size_t nvr,
                                 fmi3Float64 values[], size_t nValues) {
    COMP(comp);
    if (nvr == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    const char *what = "[getFloat64] PyObject_CallMethod";
    fmi3Status s = float_values(c, slave_call(c, M_GET_F64, what, tuple_of(1, vr_list(vr, nvr))),
                                what, nValues, values);
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance comp, const fmi3ValueReference vr[], size_t nvr,
                                 const fmi3Float64 values[], size_t nValues) {
    COMP(comp);
    if (nvr == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = slave_call(c, M_SET_F64, "[setFloat64] PyObject_CallMethod",
                             tuple_of(2, vr_list(vr, nvr), float_list(values, nValues)));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

/* get: adapter NAME(vr bytes) -> bytes of nValues items of size sz */
static fmi3Status get_values(Comp *c, const char *name, const char *what,
                             const fmi3ValueReference vr[], size_t nvr, void *out,
                             size_t nValues, size_t sz) {
    if (nvr == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    fmi3Status s = bytes_values(c, call(c, name, what, tuple_of(1, bytes_of(vr, nvr * sizeof *vr))),
                                what, out, nValues * sz);
    P.PyGILState_Release(gs);
    return s;
}

/* set: adapter NAME(vr bytes, value bytes) */
static fmi3Status set_values(Comp *c, const char *name, const char *what,
                             const fmi3ValueReference vr[], size_t nvr, const void *in,
                             size_t nValues, size_t sz) {
    if (nvr == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, name, what, tuple_of(2, bytes_of(vr, nvr * sizeof *vr),
                                               bytes_of(in, nValues * sz)));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

#define GETSET(Type, ctype, name)                                                          \
    EXPORT fmi3Status fmi3Get##Type(fmi3Instance comp, const fmi3ValueReference vr[],      \
                                    size_t nvr, ctype values[], size_t nValues) {          \
        COMP(comp);                                                                        \
        return get_values(c, "get_" name, "[get" #Type "] PyObject_CallMethod", vr, nvr,   \
                          values, nValues, sizeof *values);                                \
    }                                                                                      \
    EXPORT fmi3Status fmi3Set##Type(fmi3Instance comp, const fmi3ValueReference vr[],      \
                                    size_t nvr, const ctype values[], size_t nValues) {    \
        COMP(comp);                                                                        \
        return set_values(c, "set_" name, "[set" #Type "] PyObject_CallMethod", vr, nvr,   \
                          values, nValues, sizeof *values);                                \
    }

GETSET(Int32, fmi3Int32, "int32")
GETSET(Int64, fmi3Int64, "int64")
GETSET(UInt64, fmi3UInt64, "uint64")
GETSET(Boolean, fmi3Boolean, "boolean")

EXPORT fmi3Status fmi3GetString(fmi3Instance comp, const fmi3ValueReference vr[], size_t nvr,
                                fmi3String values[], size_t nValues) {
    COMP(comp);
    if (nvr == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, "get_string", "[getString] PyObject_CallMethod",
                       tuple_of(1, bytes_of(vr, nvr * sizeof *vr)));
    fmi3Status s = fmi3Error;
    if (r) {
        if ((size_t)P.PyTuple_Size(r) == nValues) {
            if (c->strings) P.Py_DecRef(c->strings);
            c->strings = r; /* keeps the bytes alive until the next call */
            for (size_t i = 0; i < nValues; ++i)
                values[i] = P.PyBytes_AsString(P.PyTuple_GetItem(r, (Py_ssize_t)i));
            s = fmi3OK;
        } else {
            P.PyErr_Clear();
            P.Py_DecRef(r);
            log_error(c, fmi3Error, "[getString]: the slave returned a different number of "
                                    "strings than expected");
        }
    }
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3SetString(fmi3Instance comp, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3String values[], size_t nValues) {
    COMP(comp);
    if (nvr == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *vals = P.PyTuple_New((Py_ssize_t)nValues);
    for (size_t i = 0; i < nValues; ++i) {
        const char *s = values[i] ? values[i] : "";
        P.PyTuple_SetItem(vals, (Py_ssize_t)i, bytes_of(s, strlen(s)));
    }
    PyObject *r = call(c, "set_string", "[setString] PyObject_CallMethod",
                       tuple_of(2, bytes_of(vr, nvr * sizeof *vr), vals));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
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

/* ---- FMU state ------------------------------------------------------------------------ */

/* An FMU state is the adapter's 1-tuple (a new reference) cast to fmi3FMUState. */
EXPORT fmi3Status fmi3GetFMUState(fmi3Instance comp, fmi3FMUState *state) {
    COMP(comp);
    if (!state) return fmi3Error;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, "get_state", "[_get_fmu_state] PyObject_CallMethod", NULL);
    if (r) {
        if (*state) P.Py_DecRef((PyObject *)*state); /* update: replace the old one */
        *state = (fmi3FMUState)r;
    }
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SetFMUState(fmi3Instance comp, fmi3FMUState state) {
    COMP(comp);
    if (!state) {
        log_error(c, fmi3Error, "fmi3SetFMUState: the state is NULL");
        return fmi3Error;
    }
    PyGILState_STATE gs = P.PyGILState_Ensure();
    P.Py_IncRef((PyObject *)state);
    PyObject *r = call(c, "set_state", "[_set_fmu_state] PyObject_CallMethod",
                       tuple_of(1, (PyObject *)state));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance comp, fmi3FMUState *state) {
    COMP(comp);
    if (!state || !*state) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    P.Py_DecRef((PyObject *)*state);
    P.PyGILState_Release(gs);
    *state = NULL;
    return fmi3OK;
}

static PyObject *state_bytes(Comp *c, fmi3FMUState state, const char *what) {
    P.Py_IncRef((PyObject *)state);
    return call(c, "state_to_bytes", what, tuple_of(1, (PyObject *)state));
}

EXPORT fmi3Status fmi3SerializedFMUStateSize(fmi3Instance comp, fmi3FMUState state,
                                             size_t *size) {
    COMP(comp);
    if (!state || !size) return fmi3Error;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = state_bytes(c, state, "[SerializedFMUstateSize] PyObject_CallMethod");
    if (r) {
        *size = (size_t)P.PyBytes_Size(r);
        P.Py_DecRef(r);
    }
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SerializeFMUState(fmi3Instance comp, fmi3FMUState state,
                                        fmi3Byte serializedState[], size_t size) {
    COMP(comp);
    if (!state || (!serializedState && size)) return fmi3Error;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = state_bytes(c, state, "[SerializeFMUstate] PyObject_CallMethod");
    fmi3Status s = fmi3Error;
    if (r) {
        size_t n = (size_t)P.PyBytes_Size(r);
        if (n == size) {
            if (n) memcpy(serializedState, P.PyBytes_AsString(r), n);
            s = fmi3OK;
        } else {
            log_error(c, fmi3Error, "fmi3SerializeFMUState: size differs from "
                                    "fmi3SerializedFMUStateSize");
        }
        P.Py_DecRef(r);
    }
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3DeserializeFMUState(fmi3Instance comp, const fmi3Byte serializedState[],
                                          size_t size, fmi3FMUState *state) {
    COMP(comp);
    if (!state || (!serializedState && size)) return fmi3Error;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, "state_from_bytes", "[DeSerializeFMUstate] PyObject_CallMethod",
                       tuple_of(1, bytes_of(serializedState, size)));
    if (r) {
        if (*state) P.Py_DecRef((PyObject *)*state);
        *state = (fmi3FMUState)r;
    }
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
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
EXPORT fmi3Status fmi3GetOutputDerivatives(fmi3Instance comp, const fmi3ValueReference vr[],
                                           size_t nvr, const fmi3Int32 order[],
                                           fmi3Float64 values[], size_t nValues) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    const char *what = "[getOutputDerivatives] PyObject_CallMethod";
    PyObject *fn = hot_method(c, M_GET_DER);
    fmi3Status s = fmi3Error;
    if (fn) {
        s = float_values(c, invoke(c, fn, what, tuple_of(2, vr_list(vr, nvr),
                                                           int_list(order, nvr))),
                         what, nValues, values);
    } else {
        P.PyErr_Clear();
        log_error(c, fmi3Error, "FMI function not supported by this FMU: "
                                "fmi3GetOutputDerivatives (its slave class has no method "
                                "get_output_derivatives)");
    }
    P.PyGILState_Release(gs);
    return s;
}

/* ---- co-simulation ------------------------------------------------------------------------ */

static void set_flag(fmi3Boolean *p, PyObject *t, Py_ssize_t i) {
    if (p) *p = P.PyObject_IsTrue(P.PyTuple_GetItem(t, i)) > 0;
}

/* adapter.step(t, h): slave.do_step(t, h); its Fmi3StepResult (or a bool: False is
 * fmi3Discard) -> the status and the three flags. */
EXPORT fmi3Status fmi3DoStep(fmi3Instance comp, fmi3Float64 currentCommunicationPoint,
                             fmi3Float64 communicationStepSize,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, "step", "[doStep] PyObject_CallMethod",
                       tuple_of(2, P.PyFloat_FromDouble(currentCommunicationPoint),
                                P.PyFloat_FromDouble(communicationStepSize)));
    fmi3Status s = fmi3Error;
    if (r) {
        long st = P.PyLong_AsLong(P.PyTuple_GetItem(r, 0));
        s = st < 0 || st > 4 ? fmi3Error : (fmi3Status)st;
        set_flag(eventHandlingNeeded, r, 1);
        set_flag(terminateSimulation, r, 2);
        set_flag(earlyReturn, r, 3);
        P.PyErr_Clear();
        P.Py_DecRef(r);
    } else {
        if (eventHandlingNeeded) *eventHandlingNeeded = false;
        if (terminateSimulation) *terminateSimulation = false;
        if (earlyReturn) *earlyReturn = false;
    }
    if (lastSuccessfulTime)
        *lastSuccessfulTime = s <= fmi3Warning ? currentCommunicationPoint + communicationStepSize
                                               : currentCommunicationPoint;
    P.PyGILState_Release(gs);
    return s;
}

/* ---- Model Exchange -------------------------------------------------------------------- */

EXPORT fmi3Status fmi3SetTime(fmi3Instance comp, fmi3Float64 time) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = slave_call(c, M_SET_TIME, "[setTime] PyObject_CallMethod",
                             tuple_of(1, P.PyFloat_FromDouble(time)));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance comp, const fmi3Float64 x[],
                                          size_t nContinuousStates) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = slave_call(c, M_SET_X, "[setContinuousStates] PyObject_CallMethod",
                             tuple_of(1, float_list(x, nContinuousStates)));
    if (r) P.Py_DecRef(r);
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance comp, fmi3Float64 x[],
                                          size_t nContinuousStates) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    const char *what = "[get_continuous_states] PyObject_CallMethod";
    fmi3Status s = float_values(c, slave_call(c, M_GET_X, what, NULL), what,
                                nContinuousStates, x);
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance comp, fmi3Float64 dx[],
                                                    size_t nContinuousStates) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    const char *what = "[get_continuous_state_derivatives] PyObject_CallMethod";
    fmi3Status s = float_values(c, slave_call(c, M_GET_DX, what, NULL), what,
                                nContinuousStates, dx);
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance comp, fmi3Float64 nominals[],
                                                    size_t nContinuousStates) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    const char *what = "[getNominalContinuousStates] PyObject_CallMethod";
    fmi3Status s = bytes_values(c, call(c, "nominals", what,
                                        tuple_of(1, P.PyLong_FromLong((long)nContinuousStates))),
                                what, nominals, nContinuousStates * sizeof *nominals);
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance comp, fmi3Float64 eventIndicators[],
                                         size_t nEventIndicators) {
    COMP(comp);
    if (nEventIndicators == 0) return fmi3OK;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    const char *what = "[getEventIndicators] PyObject_CallMethod";
    fmi3Status s = bytes_values(c, call(c, "indicators", what, NULL), what, eventIndicators,
                                nEventIndicators * sizeof *eventIndicators);
    P.PyGILState_Release(gs);
    return s;
}

static fmi3Status get_count(Comp *c, const char *name, const char *what, size_t *n) {
    if (!n) return fmi3Error;
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, name, what, NULL);
    fmi3Status s = fmi3Error;
    if (r) {
        long k = P.PyLong_AsLong(r);
        if (k >= 0 && !P.PyErr_Occurred()) {
            *n = (size_t)k;
            s = fmi3OK;
        } else {
            log_exception(c, what);
        }
        P.Py_DecRef(r);
    }
    P.PyGILState_Release(gs);
    return s;
}

EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance comp, size_t *nContinuousStates) {
    COMP(comp);
    return get_count(c, "n_states", "[getNumberOfContinuousStates] PyObject_CallMethod",
                     nContinuousStates);
}

EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance comp, size_t *nEventIndicators) {
    COMP(comp);
    return get_count(c, "n_indicators", "[getNumberOfEventIndicators] PyObject_CallMethod",
                     nEventIndicators);
}

EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance comp,
                                              fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                              fmi3Boolean *enterEventMode,
                                              fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    COMP(comp);
    if (enterEventMode) *enterEventMode = false;
    if (terminateSimulation) *terminateSimulation = false;
    return fmi3OK;
}

/* adapter.update(): slave.update_discrete_states() -> the five flags, nextEventTime */
EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance comp,
                                           fmi3Boolean *discreteStatesNeedUpdate,
                                           fmi3Boolean *terminateSimulation,
                                           fmi3Boolean *nominalsOfContinuousStatesChanged,
                                           fmi3Boolean *valuesOfContinuousStatesChanged,
                                           fmi3Boolean *nextEventTimeDefined,
                                           fmi3Float64 *nextEventTime) {
    COMP(comp);
    PyGILState_STATE gs = P.PyGILState_Ensure();
    PyObject *r = call(c, "update", "[updateDiscreteStates] PyObject_CallMethod", NULL);
    if (r) {
        set_flag(discreteStatesNeedUpdate, r, 0);
        set_flag(terminateSimulation, r, 1);
        set_flag(nominalsOfContinuousStatesChanged, r, 2);
        set_flag(valuesOfContinuousStatesChanged, r, 3);
        set_flag(nextEventTimeDefined, r, 4);
        if (nextEventTime) *nextEventTime = P.PyFloat_AsDouble(P.PyTuple_GetItem(r, 5));
        P.PyErr_Clear();
        P.Py_DecRef(r);
    }
    P.PyGILState_Release(gs);
    return r ? fmi3OK : fmi3Error;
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
