/*
 * paper_loop: a plain C co-simulation host of several FMI 2.0 co-simulation FMUs wired
 * together, stepped at a fixed communication step with Jacobi coupling, as the master's
 * "jacobi" algorithm steps them (pmlm_model/cosim/engine/coupling.py: settle, then
 * jacobi_step; fixed_step.py: t = start + k h, the last step ends on stop).
 *
 *   paper_loop SPEC
 *
 * SPEC is a text file, one directive a line (benchmarks/native_speed.py writes it from a
 * scenario; ``#`` starts a comment line):
 *
 *   fmu NAME DIR MODEL GUID      an instance (DIR: the unzipped FMU, an absolute path)
 *   real|integer|boolean VR X    a parameter of the last instance (boolean: 0 or 1)
 *   string VR TEXT               a string parameter (TEXT: the rest of the line)
 *   order I...                   the instances (0-based, as declared) in stepping order
 *   link DST VR_IN SRC VR_OUT    input VR_IN of instance DST is output VR_OUT of SRC
 *   record I VR                  a printed column: output VR of instance I
 *   experiment START STOP STEP N EVERY
 *                                N steps of STEP s from START (the last ends on STOP);
 *                                a row every EVERY steps, the last step and the start
 *
 * Per instance: fmi2Instantiate (loggingOn false: the logger prints what an FMU logs
 * anyway), its parameters set, fmi2SetupExperiment(start, stop), enter and exit
 * initialisation mode. Then the outputs settle in stepping order (inputs set from the
 * sources, outputs read), and every step: the inputs copied from the outputs of the step
 * before, then per instance fmi2SetReal of its inputs and fmi2DoStep(t, h, fmi2True),
 * then fmi2GetReal of the outputs a link reads (and, on a row, of the printed ones).
 *
 * stdout: a row "t col..." per record (%.17g: every double exactly). stderr, last line:
 *   paper_loop: N steps, S s simulated, wall W s, CPU C s, real-time factor R (CPU Q),
 *   U us per step
 * timed from the first step to the last (loading and initialisation not included).
 *
 * Build:  cc -std=c99 -O2 -I<fmpy>/c-code paper_loop.c -ldl -lm -o paper_loop
 * Exit codes: 2 bad SPEC, 3 dlopen failed, 4 missing symbol, 5 an FMI call failed.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

#define MAX_FMUS 8
#define MAX_VARS 64

typedef struct {
    char kind; /* r, i, b, s */
    fmi2ValueReference vr;
    double real;
    int integer;
    char *text;
} Param;

typedef struct {
    char *name, *dir, *model, *guid;
    Param params[MAX_VARS];
    int n_params;
    fmi2Component c;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *freeInstance;
    /* inputs: in_vr[j] <- outputs of instance in_src[j] at position in_pos[j] */
    fmi2ValueReference in_vr[MAX_VARS];
    double in_buf[MAX_VARS];
    int in_src[MAX_VARS], in_pos[MAX_VARS], n_in;
    /* the outputs a link reads, read after every step */
    fmi2ValueReference out_vr[MAX_VARS];
    double out_buf[MAX_VARS];
    int n_out;
    /* the printed outputs */
    fmi2ValueReference rec_vr[MAX_VARS];
    double rec_buf[MAX_VARS];
    int n_rec;
} Instance;

static Instance fmus[MAX_FMUS];
static int n_fmus, order[MAX_FMUS], n_order;
static int rec_fmu[MAX_FMUS * MAX_VARS], rec_pos[MAX_FMUS * MAX_VARS], n_cols;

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

static int bad_spec(const char *spec, int line, const char *what) {
    fprintf(stderr, "paper_loop: %s line %d: %s\n", spec, line, what);
    return 2;
}

#define CHECK(inst, call)                                                              \
    do {                                                                               \
        fmi2Status s_ = (call);                                                        \
        if (s_ > fmi2Warning) {                                                        \
            fprintf(stderr, "paper_loop: %s: %s returned status %d\n", (inst)->name,  \
                    #call, (int)s_);                                                   \
            return 5;                                                                  \
        }                                                                              \
    } while (0)

/* position of vr among instance i's step outputs (added if new) */
static int out_position(Instance *f, fmi2ValueReference vr) {
    for (int k = 0; k < f->n_out; ++k)
        if (f->out_vr[k] == vr) return k;
    if (f->n_out == MAX_VARS) return -1;
    f->out_vr[f->n_out] = vr;
    return f->n_out++;
}

static double seconds(clockid_t clock) {
    struct timespec ts;
    clock_gettime(clock, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int print_row(double t) {
    for (int i = 0; i < n_fmus; ++i) {
        Instance *f = &fmus[i];
        if (f->n_rec) CHECK(f, f->getReal(f->c, f->rec_vr, (size_t)f->n_rec, f->rec_buf));
    }
    printf("%.17g", t);
    for (int k = 0; k < n_cols; ++k) printf(" %.17g", fmus[rec_fmu[k]].rec_buf[rec_pos[k]]);
    putchar('\n');
    return 0;
}

static int load(Instance *f, double start, double stop) {
    char path[4096], resources[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->dir, f->model);
    snprintf(resources, sizeof resources, "file://%s/resources", f->dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "paper_loop: dlopen failed: %s\n", dlerror());
        return 3;
    }
#define LOAD(type, var, name)                                                       \
    type *var = (type *)dlsym(lib, #name);                                          \
    if (!var) {                                                                     \
        fprintf(stderr, "paper_loop: %s: missing symbol %s\n", path, #name);       \
        return 4;                                                                   \
    }
    LOAD(fmi2InstantiateTYPE, instantiate, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE, setup, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, enter, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, leave, fmi2ExitInitializationMode)
    LOAD(fmi2SetIntegerTYPE, setInteger, fmi2SetInteger)
    LOAD(fmi2SetBooleanTYPE, setBoolean, fmi2SetBoolean)
    LOAD(fmi2SetStringTYPE, setString, fmi2SetString)
    LOAD(fmi2SetRealTYPE, setReal, fmi2SetReal)
    LOAD(fmi2GetRealTYPE, getReal, fmi2GetReal)
    LOAD(fmi2DoStepTYPE, doStep, fmi2DoStep)
    LOAD(fmi2TerminateTYPE, terminate, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE, freeInstance, fmi2FreeInstance)
#undef LOAD
    f->setReal = setReal;
    f->getReal = getReal;
    f->doStep = doStep;
    f->terminate = terminate;
    f->freeInstance = freeInstance;
    /* static: an FMU may keep the callbacks' address for the instance's life */
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    f->c = instantiate(f->name, fmi2CoSimulation, f->guid, resources, &cb, fmi2False,
                       fmi2False);
    if (!f->c) {
        fprintf(stderr, "paper_loop: %s: fmi2Instantiate failed\n", f->name);
        return 5;
    }
    for (int k = 0; k < f->n_params; ++k) {
        Param *p = &f->params[k];
        if (p->kind == 'r') CHECK(f, setReal(f->c, &p->vr, 1, &p->real));
        if (p->kind == 'i') CHECK(f, setInteger(f->c, &p->vr, 1, &p->integer));
        if (p->kind == 'b') CHECK(f, setBoolean(f->c, &p->vr, 1, &p->integer));
        if (p->kind == 's') {
            fmi2String s = p->text;
            CHECK(f, setString(f->c, &p->vr, 1, &s));
        }
    }
    CHECK(f, setup(f->c, fmi2False, 0.0, start, fmi2True, stop));
    CHECK(f, enter(f->c));
    CHECK(f, leave(f->c));
    return 0;
}

static char *copy_text(const char *s) {
    char *d = malloc(strlen(s) + 1);
    if (d) strcpy(d, s);
    return d;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s SPEC\n", argv[0]);
        return 2;
    }
    const char *spec = argv[1];
    FILE *in = fopen(spec, "r");
    if (!in) {
        fprintf(stderr, "paper_loop: cannot read %s\n", spec);
        return 2;
    }
    double start = 0.0, stop = -1.0, h0 = 0.0;
    long n_steps = -1, every = 1;
    char line[8192];
    int ln = 0;
    while (fgets(line, sizeof line, in)) {
        ++ln;
        line[strcspn(line, "\r\n")] = 0;
        char word[32];
        int used = 0;
        if (line[0] == '#' || sscanf(line, "%31s%n", word, &used) != 1) continue;
        const char *rest = line + used;
        Instance *last = n_fmus ? &fmus[n_fmus - 1] : NULL;
        if (strcmp(word, "fmu") == 0) {
            char a[4096], b[4096], c[512], d[512];
            if (n_fmus == MAX_FMUS || sscanf(rest, "%4095s %4095s %511s %511s", a, b, c, d) != 4)
                return bad_spec(spec, ln, "expected: fmu NAME DIR MODEL GUID (8 at most)");
            Instance *f = &fmus[n_fmus++];
            f->name = copy_text(a);
            f->dir = copy_text(b);
            f->model = copy_text(c);
            f->guid = copy_text(d);
        } else if (!strcmp(word, "real") || !strcmp(word, "integer") ||
                   !strcmp(word, "boolean") || !strcmp(word, "string")) {
            if (!last || last->n_params == MAX_VARS)
                return bad_spec(spec, ln, "a parameter before any fmu line (or too many)");
            Param *p = &last->params[last->n_params++];
            unsigned vr;
            int n = 0;
            p->kind = word[0]; /* r, i, b, s */
            if (sscanf(rest, "%u %n", &vr, &n) != 1)
                return bad_spec(spec, ln, "expected: KIND VR VALUE");
            p->vr = vr;
            if (p->kind == 'r' && sscanf(rest + n, "%lf", &p->real) != 1)
                return bad_spec(spec, ln, "expected a real value");
            if ((p->kind == 'i' || p->kind == 'b') && sscanf(rest + n, "%d", &p->integer) != 1)
                return bad_spec(spec, ln, "expected an integer value");
            if (p->kind == 's') p->text = copy_text(rest + n);
        } else if (strcmp(word, "order") == 0) {
            int n = 0, i;
            while (n_order < MAX_FMUS && sscanf(rest, "%d%n", &i, &n) == 1) {
                if (i < 0 || i >= n_fmus) return bad_spec(spec, ln, "no such instance");
                order[n_order++] = i;
                rest += n;
            }
        } else if (strcmp(word, "link") == 0) {
            int dst, src;
            unsigned vr_in, vr_out;
            if (sscanf(rest, "%d %u %d %u", &dst, &vr_in, &src, &vr_out) != 4 || dst < 0 ||
                dst >= n_fmus || src < 0 || src >= n_fmus)
                return bad_spec(spec, ln, "expected: link DST VR_IN SRC VR_OUT (instances)");
            Instance *f = &fmus[dst];
            int pos = out_position(&fmus[src], vr_out);
            if (f->n_in == MAX_VARS || pos < 0) return bad_spec(spec, ln, "too many links");
            f->in_vr[f->n_in] = vr_in;
            f->in_src[f->n_in] = src;
            f->in_pos[f->n_in++] = pos;
        } else if (strcmp(word, "record") == 0) {
            int i;
            unsigned vr;
            if (sscanf(rest, "%d %u", &i, &vr) != 2 || i < 0 || i >= n_fmus ||
                fmus[i].n_rec == MAX_VARS)
                return bad_spec(spec, ln, "expected: record I VR");
            rec_fmu[n_cols] = i;
            rec_pos[n_cols++] = fmus[i].n_rec;
            fmus[i].rec_vr[fmus[i].n_rec++] = vr;
        } else if (strcmp(word, "experiment") == 0) {
            if (sscanf(rest, "%lf %lf %lf %ld %ld", &start, &stop, &h0, &n_steps, &every) != 5 ||
                n_steps < 1 || every < 1 || h0 <= 0)
                return bad_spec(spec, ln, "expected: experiment START STOP STEP N EVERY");
        } else {
            return bad_spec(spec, ln, "unknown directive");
        }
    }
    fclose(in);
    if (!n_fmus || n_order != n_fmus || n_steps < 1)
        return bad_spec(spec, ln, "needs fmu lines, an order of all of them, an experiment");

    for (int i = 0; i < n_fmus; ++i) { /* as the master's System.initialize */
        int rc = load(&fmus[i], start, stop);
        if (rc) return rc;
    }
    for (int o = 0; o < n_order; ++o) { /* settle: coupling.settle */
        Instance *f = &fmus[order[o]];
        for (int j = 0; j < f->n_in; ++j) f->in_buf[j] = fmus[f->in_src[j]].out_buf[f->in_pos[j]];
        if (f->n_in) CHECK(f, f->setReal(f->c, f->in_vr, (size_t)f->n_in, f->in_buf));
        if (f->n_out) CHECK(f, f->getReal(f->c, f->out_vr, (size_t)f->n_out, f->out_buf));
    }
    if (print_row(start)) return 5;

    double wall = seconds(CLOCK_MONOTONIC), cpu = seconds(CLOCK_PROCESS_CPUTIME_ID);
    for (long k = 0; k < n_steps; ++k) { /* fixed_step.FixedStep with jacobi_step */
        double t = start + (double)k * h0;
        double h = k < n_steps - 1 ? h0 : stop - t;
        for (int o = 0; o < n_order; ++o) {
            Instance *f = &fmus[order[o]];
            for (int j = 0; j < f->n_in; ++j)
                f->in_buf[j] = fmus[f->in_src[j]].out_buf[f->in_pos[j]];
        }
        for (int o = 0; o < n_order; ++o) {
            Instance *f = &fmus[order[o]];
            if (f->n_in) CHECK(f, f->setReal(f->c, f->in_vr, (size_t)f->n_in, f->in_buf));
            CHECK(f, f->doStep(f->c, t, h, fmi2True));
        }
        for (int o = 0; o < n_order; ++o) {
            Instance *f = &fmus[order[o]];
            if (f->n_out) CHECK(f, f->getReal(f->c, f->out_vr, (size_t)f->n_out, f->out_buf));
        }
        if ((k + 1) % every == 0 || k == n_steps - 1) {
            if (print_row(t + h)) return 5;
        }
    }
    cpu = seconds(CLOCK_PROCESS_CPUTIME_ID) - cpu;
    wall = seconds(CLOCK_MONOTONIC) - wall;
    double simulated = stop - start;
    fflush(stdout);
    fprintf(stderr,
            "paper_loop: %ld steps, %.6g s simulated, wall %.6f s, CPU %.6f s, real-time "
            "factor %.1f (CPU %.1f), %.3f us per step\n",
            n_steps, simulated, wall, cpu, simulated / wall, simulated / cpu,
            wall / (double)n_steps * 1e6);
    for (int i = 0; i < n_fmus; ++i) {
        CHECK(&fmus[i], fmus[i].terminate(fmus[i].c));
        fmus[i].freeInstance(fmus[i].c);
    }
    /* no dlclose: an embedded CPython (the Python FMUs' binary) is not to be unloaded */
    return 0;
}
