/*
 * Minimal FMI 2.0 co-simulation host in C (no Python of its own) for PipController.fmu.
 *
 * Usage:
 *   host <unzipped-fmu-dir> <modelIdentifier> <guid> <inputs.csv> <step_s>
 *        <in_vrs> <out_vrs> [main|thread]
 *
 * in_vrs / out_vrs are comma-separated value references (Real). inputs.csv has a header line
 * and one row per communication step with one column per input ("nan" allowed). For each
 * step the host sets the inputs, calls fmi2DoStep(t = k * step, step) and prints the outputs
 * as one CSV row (%.17g) on stdout. Log messages of the FMU go to stderr. With "thread" the
 * steps run on a worker thread (POSIX threads), as hosts that step FMUs in parallel do; the FMU
 * is instantiated, terminated and freed on the main thread either way.
 *
 * pythonfmu binaries need libpython at load time: run with
 *   LD_PRELOAD=<libpython3.X.so>  PYTHONHOME=<base prefix>  PYTHONPATH=<site-packages>:<project>
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 256
#define MAX_LINE 65536

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s|%d|%s] ", name ? name : "", (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static size_t parse_vrs(const char *text, fmi2ValueReference *out) {
    size_t n = 0;
    char *copy = strdup(text);
    for (char *tok = strtok(copy, ","); tok && n < MAX_VARS; tok = strtok(NULL, ","))
        out[n++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
    free(copy);
    return n;
}

#define LOAD(T, name)                                                         \
    T name = (T)dlsym(lib, #name);                                            \
    if (!name) { fprintf(stderr, "missing symbol %s\n", #name); return 3; }

#define CHECK(call)                                                           \
    do { fmi2Status s_ = (call);                                              \
         if (s_ > fmi2Warning) { fprintf(stderr, "%s failed: %d\n", #call, (int)s_); \
                                 return 4; } } while (0)

/* The communication steps: one row of inputs.csv per step, one row of outputs printed. */
struct steps {
    fmi2Component c;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    const char *csv;
    double step;
    const fmi2ValueReference *in_vr, *out_vr;
    size_t n_in, n_out;
    int rc;
};

static int run_steps(struct steps *s) {
    FILE *f = fopen(s->csv, "r");
    if (!f) { fprintf(stderr, "cannot open %s\n", s->csv); return 3; }
    static char line[MAX_LINE];
    if (!fgets(line, sizeof line, f)) { fprintf(stderr, "empty %s\n", s->csv); return 3; }
    fmi2Real in[MAX_VARS], out[MAX_VARS];
    long k = 0;
    int rc = 0;
    while (!rc && fgets(line, sizeof line, f)) {
        char *p = line;
        for (size_t i = 0; i < s->n_in; i++) {
            in[i] = strtod(p, &p);
            if (*p == ',') p++;
        }
        if (s->set_real(s->c, s->in_vr, s->n_in, in) > fmi2Warning
            || s->do_step(s->c, (double)k * s->step, s->step, fmi2True) > fmi2Warning
            || s->get_real(s->c, s->out_vr, s->n_out, out) > fmi2Warning) {
            fprintf(stderr, "step %ld failed\n", k);
            rc = 4;
            break;
        }
        for (size_t i = 0; i < s->n_out; i++) printf(i ? ",%.17g" : "%.17g", out[i]);
        printf("\n");
        k++;
    }
    fclose(f);
    return rc;
}

static void *steps_thread(void *arg) {
    struct steps *s = arg;
    s->rc = run_steps(s);
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 8 && !(argc == 9 && (!strcmp(argv[8], "main") || !strcmp(argv[8], "thread")))) {
        fprintf(stderr, "usage: %s dir modelIdentifier guid inputs.csv step_s in_vrs out_vrs"
                " [main|thread]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3], *csv = argv[4];
    double step = strtod(argv[5], NULL);
    fmi2ValueReference in_vr[MAX_VARS], out_vr[MAX_VARS];
    size_t n_in = parse_vrs(argv[6], in_vr), n_out = parse_vrs(argv[7], out_vr);

    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); return 3; }
    snprintf(uri, sizeof uri, "file://%s/resources", dir);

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
    fmi2Component c = fmi2Instantiate("c_host", fmi2CoSimulation, guid, uri, &cb, fmi2False,
                                      fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 4; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));

    struct steps s = {c, fmi2SetReal, fmi2GetReal, fmi2DoStep, csv, step, in_vr, out_vr, n_in,
                      n_out, 0};
    if (argc == 9 && !strcmp(argv[8], "thread")) {
        pthread_t worker;
        if (pthread_create(&worker, NULL, steps_thread, &s) || pthread_join(worker, NULL)) {
            fprintf(stderr, "cannot run the steps on a thread\n");
            return 5;
        }
    } else {
        s.rc = run_steps(&s);
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    if (s.rc) return s.rc;
    /* no dlclose: unloading an embedded interpreter's extension binaries is not safe */
    return 0;
}
