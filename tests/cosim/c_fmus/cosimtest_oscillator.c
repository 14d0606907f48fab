/* Test FMU written in C (FMI 2.0 co-simulation, no Python): a damped mass on a spring.
 *
 *   m x'' = gain * F - k x - c x'     (F negated while the Boolean input reverse is true)
 *
 * integrated with classical Runge-Kutta at a fixed internal step of 1e-4 s (the communication
 * step must be a whole number of them). It exercises what the project's pythonfmu FMUs do not:
 * a binary with no interpreter, canHandleVariableCommunicationStepSize="false" (a doStep whose
 * size differs from the first one is refused with fmi2Error), Integer and Boolean inputs, a
 * String parameter, and an FMU that ends the simulation itself: once the time reaches stop_at_s
 * (when > 0) doStep stops there and returns fmi2Discard, with fmi2Terminated true in
 * fmi2GetBooleanStatus (or false when terminate_on_stop is false: a plain failed step).
 *
 * log_error_at_s (when > 0): the first doStep at or after it logs a message at fmi2Error
 * status and still returns fmi2OK (an FMU that reports a problem and carries on).
 *
 * trace_path (String parameter): when not empty, every FMI call is appended to that file, one
 * name per line (fmi2DoStep as "fmi2DoStep <t> <h>"), so a test can check the host's call
 * sequence against the FMI 2.0 state machine.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_test_fmu.h"

#define GUID "{7d3c6f0e-2b1a-4c55-9e1d-5a0c0f1e0b01}"
#define H_INTERNAL_S 1e-4

enum { VR_TIME, VR_FORCE, VR_MASS, VR_STIFFNESS, VR_DAMPING, VR_X0, VR_X, VR_V, VR_STOP_AT,
       VR_LOG_ERROR_AT, N_REAL };
enum { VR_N_STEPS = 0, VR_GAIN = 1, N_INT };
enum { VR_MOVING_RIGHT = 0, VR_REVERSE = 1, VR_TERMINATE_ON_STOP = 2, N_BOOL };
enum { VR_TRACE = 0, N_STRING };

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer i[N_INT];
    fmi2Boolean b[N_BOOL];
    char *trace_path;
    fmi2CallbackFunctions cb;
    fmi2String name;
    double first_step_s;
    double last_successful_s;
    fmi2Boolean terminated;
    fmi2Boolean logged_error;
    int mode; /* 0 instantiated, 1 initialization, 2 stepping, 3 terminated */
} Osc;

static void trace(Osc *o, const char *fmt, ...) {
    if (o->trace_path == NULL || o->trace_path[0] == '\0') return;
    FILE *f = fopen(o->trace_path, "a");
    if (f == NULL) return;
    va_list ap;
    va_start(ap, fmt);
    vfprintf(f, fmt, ap);
    va_end(ap);
    fputc('\n', f);
    fclose(f);
}

static void log_error(Osc *o, const char *msg) {
    if (o->cb.logger) o->cb.logger(o->cb.componentEnvironment, o->name, fmi2Error, "error", msg);
}

static char *copy_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *c = malloc(n);
    if (c) memcpy(c, s, n);
    return c;
}

/* ---------------------------------------------------------------- model */

static double force_N(const Osc *o) {
    double f = o->r[VR_FORCE] * (double)o->i[VR_GAIN];
    return o->b[VR_REVERSE] ? -f : f;
}

static void derivatives(const Osc *o, double x, double v, double *dx, double *dv) {
    *dx = v;
    *dv = (force_N(o) - o->r[VR_STIFFNESS] * x - o->r[VR_DAMPING] * v) / o->r[VR_MASS];
}

static void rk4(Osc *o, double h) {
    double x = o->r[VR_X], v = o->r[VR_V];
    double k1x, k1v, k2x, k2v, k3x, k3v, k4x, k4v;
    derivatives(o, x, v, &k1x, &k1v);
    derivatives(o, x + 0.5 * h * k1x, v + 0.5 * h * k1v, &k2x, &k2v);
    derivatives(o, x + 0.5 * h * k2x, v + 0.5 * h * k2v, &k3x, &k3v);
    derivatives(o, x + h * k3x, v + h * k3v, &k4x, &k4v);
    o->r[VR_X] = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x);
    o->r[VR_V] = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
}

static void outputs(Osc *o) { o->b[VR_MOVING_RIGHT] = o->r[VR_V] > 0.0; }

/* ---------------------------------------------------------------- common functions */


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Osc *o = calloc(1, sizeof(Osc));
    if (o == NULL) return NULL;
    o->cb = *cb;
    o->name = copy_string(name ? name : "");
    o->trace_path = copy_string("");
    o->r[VR_MASS] = 1.0;
    o->r[VR_STIFFNESS] = 100.0;
    o->r[VR_DAMPING] = 0.5;
    o->r[VR_X0] = 0.1;
    o->i[VR_GAIN] = 1;
    o->b[VR_TERMINATE_ON_STOP] = fmi2True;
    return o;
}

void fmi2FreeInstance(fmi2Component c) {
    Osc *o = c;
    if (o == NULL) return;
    trace(o, "fmi2FreeInstance");
    free((void *)o->name);
    free(o->trace_path);
    free(o);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    Osc *o = c;
    o->r[VR_TIME] = start;
    o->last_successful_s = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Osc *o = c;
    trace(o, "fmi2EnterInitializationMode");
    if (!(o->r[VR_MASS] > 0.0)) {
        log_error(o, "mass_kg must be > 0");
        return fmi2Error;
    }
    o->mode = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Osc *o = c;
    trace(o, "fmi2ExitInitializationMode");
    o->r[VR_X] = o->r[VR_X0];
    o->r[VR_V] = 0.0;
    outputs(o);
    o->mode = 2;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Osc *o = c;
    trace(o, "fmi2Terminate");
    o->mode = 3;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

/* ---------------------------------------------------------------- getters and setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Osc *o = c;
    if (o->mode == 1) o->r[VR_X] = o->r[VR_X0]; /* the initial state follows x0_m */
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        v[k] = o->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_INT) return fmi2Error;
        v[k] = o->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_BOOL) return fmi2Error;
        v[k] = o->b[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_TRACE) return fmi2Error;
        v[k] = o->trace_path;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL || vr[k] == VR_TIME || vr[k] == VR_X || vr[k] == VR_V) {
            log_error(o, "fmi2SetReal: not an input or parameter");
            return fmi2Error;
        }
        if (o->mode >= 2 && vr[k] != VR_FORCE) {
            log_error(o, "fmi2SetReal: a fixed parameter cannot change after initialization");
            return fmi2Error;
        }
        o->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_GAIN) return fmi2Error;
        o->i[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_REVERSE && vr[k] != VR_TERMINATE_ON_STOP) return fmi2Error;
        o->b[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    Osc *o = c;
    for (size_t k = 0; k < n; k++) {
        /* a fixed parameter: before and during initialization (FMI 2.0, 4.2.4) */
        if (vr[k] != VR_TRACE || o->mode >= 2) return fmi2Error;
        char *s = copy_string(v[k] ? v[k] : "");
        if (s == NULL) return fmi2Error;
        free(o->trace_path);
        o->trace_path = s;
        trace(o, "fmi2SetString trace_path"); /* the first line of a trace */
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void)no_prior;
    Osc *o = c;
    trace(o, "fmi2DoStep %.9f %.9f", t, h);
    if (o->mode != 2) {
        log_error(o, "fmi2DoStep outside the stepping mode");
        return fmi2Error;
    }
    if (o->first_step_s == 0.0) o->first_step_s = h;
    if (fabs(h - o->first_step_s) > 1e-12) {
        char msg[160];
        snprintf(msg, sizeof msg, "variable communication step size is not supported: %.9g s "
                 "after %.9g s", h, o->first_step_s);
        log_error(o, msg);
        return fmi2Error;
    }
    double n_f = h / H_INTERNAL_S;
    long n = lround(n_f);
    if (n < 1 || fabs(n_f - (double)n) > 1e-6) {
        log_error(o, "the communication step must be a whole number of 1e-4 s");
        return fmi2Error;
    }
    double log_at = o->r[VR_LOG_ERROR_AT];
    if (log_at > 0.0 && t >= log_at - 1e-9 && !o->logged_error) {
        o->logged_error = fmi2True;
        log_error(o, "log_error_at_s reached (the FMU carries on)");
    }
    double stop = o->r[VR_STOP_AT];
    for (long j = 0; j < n; j++) {
        double tj = t + (double)j * H_INTERNAL_S;
        if (stop > 0.0 && tj >= stop - 1e-9) {
            o->r[VR_TIME] = tj;
            o->last_successful_s = tj;
            outputs(o);
            o->terminated = o->b[VR_TERMINATE_ON_STOP];
            if (!o->terminated && o->cb.logger)  /* a failed step says why; an end need not */
                o->cb.logger(o->cb.componentEnvironment, o->name, fmi2Discard, "stop",
                             "stop_at_s reached");
            return fmi2Discard;
        }
        rk4(o, H_INTERNAL_S);
    }
    o->r[VR_TIME] = t + h;
    o->last_successful_s = t + h;
    o->i[VR_N_STEPS] += 1;
    outputs(o);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    Osc *o = c;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = o->last_successful_s;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    Osc *o = c;
    trace(o, "fmi2GetBooleanStatus");
    if (s != fmi2Terminated) return fmi2Discard;
    *v = o->terminated;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}

/* ---------------------------------------------------------------- not supported */

#include "fmi2_state_unsupported.h"
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}
