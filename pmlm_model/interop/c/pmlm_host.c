/*
 * pmlm_host: a minimal non-Python FMI 2.0 co-simulation host for one PMLM FMU.
 *
 * It does what a Simulink-style tool does: load the FMU's binary (dlopen; LoadLibrary on
 * Windows), instantiate it,
 * drive one real input with v(t) = V sin(2 pi f t), step it, print t, v, y per step
 * (y: one real output).
 *
 *   pmlm_host [-l] [-r VR=REAL]... [-S VR=TEXT]... FMU_DIR MODEL GUID FORM STEPS H VR_IN VR_OUT
 *             [V F]
 *
 * FMU_DIR  the unzipped FMU (an absolute path; binaries/linux64/MODEL.so, on Windows
 *          binaries/win64/MODEL.dll; resources/)
 * MODEL    the modelIdentifier; GUID the guid attribute of its modelDescription.xml
 * FORM     how fmuResourceLocation is written (FMI 2.0, 2.1.5: an RFC 3986 file URI):
 *            uri        file:///p with each byte outside [A-Za-z0-9-._~/] as %XX
 *                       (what fmpy and Python's Path.as_uri() give; on Windows p is
 *                       the path with '/' for '\' and a '/' before its drive, C:/...)
 *            short      file:/p, same escapes
 *            localhost  file://localhost/p, same escapes
 *            raw        file://p, p unescaped (not a valid URI with spaces; common)
 *            path       p itself (not a URI; some importers pass it)
 * STEPS, H number of communication steps and their size (s)
 * VR_IN    value reference of the driven real input, or - for none
 * VR_OUT   value reference of the printed real output
 * V, F     amplitude and frequency (Hz) of the input, default 10, 5
 * -l       instantiate with loggingOn = fmi2True
 * -r, -S   set a real / string parameter in initialization mode (fmi2SetReal/String)
 *
 * Build:  cc -std=c99 -I<fmpy>/c-code pmlm_host.c -ldl -lm -o pmlm_host
 *         zig cc -target x86_64-windows-gnu -std=c99 -I<fmpy>/c-code pmlm_host.c
 *             -o pmlm_host.exe   (Windows; tests/test_win64_fmus.py runs it under wine)
 * Nothing else is needed: the FMU's binary finds a Python by itself (see docs/interop.md).
 * Exit codes: 2 usage, 3 loading the binary failed, 4 missing symbol, 5 an FMI call
 * failed.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#ifdef _WIN32
#include <stdint.h>
#include <windows.h>
#define BINARY "%s\\binaries\\win64\\%s.dll"
#define RESOURCES "%s\\resources"
typedef HMODULE library;
static library lib_open(const char *path) { return LoadLibraryA(path); }
static void *lib_sym(library lib, const char *name) {
    return (void *)(uintptr_t)GetProcAddress(lib, name);
}
static const char *lib_error(void) {
    static char text[40];
    snprintf(text, sizeof text, "LoadLibrary error %lu", (unsigned long)GetLastError());
    return text;
}
#else
#include <dlfcn.h>
#define BINARY "%s/binaries/linux64/%s.so"
#define RESOURCES "%s/resources"
typedef void *library;
static library lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(library lib, const char *name) { return dlsym(lib, name); }
static const char *lib_error(void) { return dlerror(); }
#endif

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] status %d %s: ", instance ? instance : "?", (int)status,
            category ? category : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define LOAD(type, name)                                                          \
    type name = (type)lib_sym(lib, #name);                                        \
    if (!name) {                                                                  \
        fprintf(stderr, "pmlm_host: missing symbol %s\n", #name);               \
        return 4;                                                                 \
    }

#define CHECK(call)                                                               \
    do {                                                                          \
        fmi2Status s_ = (call);                                                   \
        if (s_ > fmi2Warning) {                                                   \
            fprintf(stderr, "pmlm_host: %s returned status %d\n", #call, (int)s_); \
            return 5;                                                             \
        }                                                                         \
    } while (0)

/* path -> URI path part: bytes outside the unreserved set and '/' as %XX (on Windows
   '\\' as '/', and C:\\p as /C:/p) */
static void escape(const char *p, char *out, size_t n) {
    static const char hex[] = "0123456789ABCDEF";
    size_t j = 0;
#ifdef _WIN32
    if (p[0] && p[1] == ':' && n > 4) {
        out[j++] = '/';
        out[j++] = p[0];
        out[j++] = ':';
        p += 2;
    }
#endif
    for (; *p && j + 4 < n; ++p) {
        unsigned char ch = (unsigned char)*p;
#ifdef _WIN32
        if (ch == '\\') ch = '/';
#endif
        if ((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') ||
            strchr("-._~/", ch)) {
            out[j++] = (char)ch;
        } else {
            out[j++] = '%';
            out[j++] = hex[ch >> 4];
            out[j++] = hex[ch & 15];
        }
    }
    out[j] = 0;
}

#define MAX_SETS 32

int main(int argc, char **argv) {
    int logging = 0, nsets = 0;
    char kinds[MAX_SETS];
    const char *sets[MAX_SETS];
    const char *prog = argv[0];
    while (argc > 1 && argv[1][0] == '-' && argv[1][1] && !argv[1][2]) {
        char o = argv[1][1];
        if (o == 'l') {
            logging = 1;
        } else if ((o == 'r' || o == 'S') && argc > 2 && nsets < MAX_SETS &&
                   strchr(argv[2], '=')) {
            kinds[nsets] = o;
            sets[nsets++] = argv[2];
            ++argv;
            --argc;
        } else {
            break;
        }
        ++argv;
        --argc;
    }
    if (argc < 9) {
        fprintf(stderr, "usage: %s [-l] [-r VR=REAL]... [-S VR=TEXT]... FMU_DIR MODEL GUID "
                "FORM STEPS H VR_IN VR_OUT [V F]\n", prog);
        return 2;
    }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3], *form = argv[4];
    long steps = strtol(argv[5], NULL, 10);
    double h = strtod(argv[6], NULL);
    int has_in = strcmp(argv[7], "-") != 0;
    fmi2ValueReference vr_in = has_in ? (fmi2ValueReference)strtoul(argv[7], NULL, 10) : 0;
    fmi2ValueReference vr_out = (fmi2ValueReference)strtoul(argv[8], NULL, 10);
    double amp = argc > 9 ? strtod(argv[9], NULL) : 10.0;
    double freq = argc > 10 ? strtod(argv[10], NULL) : 5.0;

    char path[4096], res[4096], esc[12288], resources[12400];
    snprintf(path, sizeof path, BINARY, dir, model);
    snprintf(res, sizeof res, RESOURCES, dir);
    escape(res, esc, sizeof esc);
    if (strcmp(form, "uri") == 0) {
        snprintf(resources, sizeof resources, "file://%s", esc);
    } else if (strcmp(form, "short") == 0) {
        snprintf(resources, sizeof resources, "file:%s", esc);
    } else if (strcmp(form, "localhost") == 0) {
        snprintf(resources, sizeof resources, "file://localhost%s", esc);
    } else if (strcmp(form, "raw") == 0) {
        snprintf(resources, sizeof resources, "file://%s", res);
    } else if (strcmp(form, "path") == 0) {
        snprintf(resources, sizeof resources, "%s", res);
    } else {
        fprintf(stderr, "pmlm_host: unknown FORM %s (uri, short, localhost, raw, path)\n", form);
        return 2;
    }

    library lib = lib_open(path);
    if (!lib) {
        fprintf(stderr, "pmlm_host: loading %s failed: %s\n", path, lib_error());
        return 3;
    }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    LOAD(fmi2SetRealTYPE *, fmi2SetReal)
    LOAD(fmi2SetStringTYPE *, fmi2SetString)
    LOAD(fmi2GetRealTYPE *, fmi2GetReal)
    LOAD(fmi2DoStepTYPE *, fmi2DoStep)
    LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate(model, fmi2CoSimulation, guid, resources, &cb,
                                      fmi2False, logging ? fmi2True : fmi2False);
    if (!c) {
        fprintf(stderr, "pmlm_host: fmi2Instantiate failed (fmuResourceLocation %s)\n",
                resources);
        return 5;
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, steps * h));
    CHECK(fmi2EnterInitializationMode(c));
    for (int i = 0; i < nsets; ++i) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(sets[i], NULL, 10);
        const char *text = strchr(sets[i], '=') + 1;
        if (kinds[i] == 'r') {
            double x = strtod(text, NULL);
            CHECK(fmi2SetReal(c, &vr, 1, &x));
        } else {
            CHECK(fmi2SetString(c, &vr, 1, &text));
        }
    }
    CHECK(fmi2ExitInitializationMode(c));
    double y = 0.0;
    CHECK(fmi2GetReal(c, &vr_out, 1, &y));
    printf("%.17g %.17g %.17g\n", 0.0, 0.0, y);
    const double two_pi = 6.283185307179586;
    for (long k = 0; k < steps; ++k) {
        double t = k * h;
        double v = has_in ? amp * sin(two_pi * freq * t) : 0.0;
        if (has_in) CHECK(fmi2SetReal(c, &vr_in, 1, &v));
        CHECK(fmi2DoStep(c, t, h, fmi2True));
        CHECK(fmi2GetReal(c, &vr_out, 1, &y));
        printf("%.17g %.17g %.17g\n", t + h, v, y);
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    /* no dlclose: an embedded CPython does not support being unloaded */
    return 0;
}
