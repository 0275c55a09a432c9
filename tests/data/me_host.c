/*
 * me_host: a minimal non-Python FMI 2.0 Model Exchange host for one PMLM FMU (a test aid).
 *
 *   me_host FMU_DIR MODEL GUID NX [VR=REAL]...
 *
 * dlopen FMU_DIR/binaries/linux64/MODEL.so, fmi2Instantiate(fmi2ModelExchange) with the
 * resource location file://FMU_DIR/resources, set the real parameters VR=REAL, initialise,
 * make the first event update, enter continuous-time mode, then print one line:
 * the number of states NX (numberOfContinuousStates of the modelDescription), the
 * states, their derivatives and the next event time (or -).
 * Exit codes: 2 usage, 3 dlopen failed, 4 missing symbol, 5 an FMI call failed.
 */
#include <dlfcn.h>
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
        fprintf(stderr, "me_host: missing symbol %s\n", #name);                  \
        return 4;                                                                 \
    }

#define CHECK(call)                                                               \
    do {                                                                          \
        if ((call) > fmi2Warning) {                                               \
            fprintf(stderr, "me_host: %s failed\n", #call);                       \
            return 5;                                                             \
        }                                                                         \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: me_host FMU_DIR MODEL GUID NX [VR=REAL]...\n");
        return 2;
    }
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "me_host: dlopen failed: %s\n", dlerror());
        return 3;
    }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    LOAD(fmi2SetRealTYPE *, fmi2SetReal)
    LOAD(fmi2NewDiscreteStatesTYPE *, fmi2NewDiscreteStates)
    LOAD(fmi2EnterContinuousTimeModeTYPE *, fmi2EnterContinuousTimeMode)
    LOAD(fmi2SetTimeTYPE *, fmi2SetTime)
    LOAD(fmi2GetContinuousStatesTYPE *, fmi2GetContinuousStates)
    LOAD(fmi2GetDerivativesTYPE *, fmi2GetDerivatives)
    LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate(argv[2], fmi2ModelExchange, argv[3], uri, &cb,
                                      fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "me_host: fmi2Instantiate(fmi2ModelExchange) failed\n");
        return 5;
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    for (int i = 5; i < argc; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        const char *eq = strchr(argv[i], '=');
        fmi2Real x = eq ? strtod(eq + 1, NULL) : 0.0;
        CHECK(fmi2SetReal(c, &vr, 1, &x));
    }
    CHECK(fmi2ExitInitializationMode(c));
    fmi2EventInfo info = {fmi2True, fmi2False, fmi2False, fmi2False, fmi2False, 0.0};
    while (info.newDiscreteStatesNeeded)
        CHECK(fmi2NewDiscreteStates(c, &info));
    CHECK(fmi2EnterContinuousTimeMode(c));
    CHECK(fmi2SetTime(c, 0.0));
    fmi2Real x[8] = {0}, dx[8] = {0};
    size_t nx = (size_t)strtoul(argv[4], NULL, 10);
    if (nx > 8)
        return 2;
    if (nx > 0) {
        CHECK(fmi2GetContinuousStates(c, x, nx));
        CHECK(fmi2GetDerivatives(c, dx, nx));
    }
    printf("%zu", nx);
    for (size_t i = 0; i < nx; i++)
        printf(" %.17g", x[i]);
    for (size_t i = 0; i < nx; i++)
        printf(" %.17g", dx[i]);
    if (info.nextEventTimeDefined)
        printf(" %.17g\n", info.nextEventTime);
    else
        printf(" -\n");
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
