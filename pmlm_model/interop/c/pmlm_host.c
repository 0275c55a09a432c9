/*
 * pmlm_host: a minimal non-Python FMI 2.0 co-simulation host for the PMLMPlant FMU.
 *
 * It does what a Simulink-style tool does: dlopen the FMU's binary, instantiate it,
 * step it with a voltage profile v(t) = V sin(2 pi f t) and print t, v, y per step.
 *
 *   pmlm_host FMU_DIR GUID VR_V VR_Y STEPS H [V F]
 *
 * FMU_DIR  the unzipped FMU (binaries/linux64/PMLMPlant.so, resources/)
 * GUID     the guid attribute of its modelDescription.xml
 * VR_V     value reference of the input v, VR_Y of the output y
 * STEPS, H number of communication steps and their size (s); V (V), F (Hz) default 10, 5
 *
 * Build:  gcc -std=c99 -I<fmpy>/c-code pmlm_host.c -ldl -o pmlm_host
 * A pythonfmu FMU takes the Python C API from the host process, so a C host must
 * preload libpython:  LD_PRELOAD=<libpython3.X.so.1.0> ./pmlm_host ...
 * Without it, dlopen fails with "undefined symbol: Py..." (exit code 3).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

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
    type name = (type)dlsym(lib, #name);                                          \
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

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: %s FMU_DIR GUID VR_V VR_Y STEPS H [V F]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1], *guid = argv[2];
    fmi2ValueReference vr_v = (fmi2ValueReference)strtoul(argv[3], NULL, 10);
    fmi2ValueReference vr_y = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    long steps = strtol(argv[5], NULL, 10);
    double h = strtod(argv[6], NULL);
    double amp = argc > 7 ? strtod(argv[7], NULL) : 10.0;
    double freq = argc > 8 ? strtod(argv[8], NULL) : 5.0;

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/PMLMPlant.so", dir);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);

    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "pmlm_host: dlopen failed: %s\n", dlerror());
        return 3;
    }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    LOAD(fmi2SetRealTYPE *, fmi2SetReal)
    LOAD(fmi2GetRealTYPE *, fmi2GetReal)
    LOAD(fmi2DoStepTYPE *, fmi2DoStep)
    LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("plant", fmi2CoSimulation, guid, resources, &cb,
                                      fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "pmlm_host: fmi2Instantiate failed\n");
        return 5;
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, steps * h));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    double y = 0.0;
    CHECK(fmi2GetReal(c, &vr_y, 1, &y));
    printf("%.17g %.17g %.17g\n", 0.0, 0.0, y);
    const double two_pi = 6.283185307179586;
    for (long k = 0; k < steps; ++k) {
        double t = k * h;
        double v = amp * sin(two_pi * freq * t);
        CHECK(fmi2SetReal(c, &vr_v, 1, &v));
        CHECK(fmi2DoStep(c, t, h, fmi2True));
        CHECK(fmi2GetReal(c, &vr_y, 1, &y));
        printf("%.17g %.17g %.17g\n", t + h, v, y);
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    /* no dlclose: an embedded CPython does not support being unloaded */
    return 0;
}
