/* Test FMU written in C (FMI 2.0 model exchange only, no Python): a bouncing ball.
 *
 *   h' = v,  v' = -g + accel_in      (accel_in: a continuous Real input)
 *
 * State event: when h falls to the floor (the continuous input floor_m, 0 by default; event
 * indicator h - floor) with v < 0 the ball bounces (h = floor, v = -e v, bounces + 1); a floor
 * raised above a falling ball bounces it at that event too;
 * stop_after_bounces > 0 ends the simulation at that bounce (terminateSimulation).
 * Time events: with sample_period_s > 0, h_sampled_m takes the value of h at each
 * k * sample_period_s (k >= 1) and n_samples counts them.
 * Discrete input: raising the Integer input kicks by n adds n * kick_mps to v, at the event in
 * which the host sets it (a discrete input can only be set in event or initialization mode).
 * fail_at_s > 0: fmi2GetDerivatives fails (fmi2Error, logged) from that time on.
 * nominal_after_bounce > 0: from the first bounce on, the nominal of both states (1 before),
 * reported with nominalsOfContinuousStatesChanged.
 * step_event_at_s > 0: the first fmi2CompletedIntegratorStep at or after that time asks for
 * an event (enterEventMode); step_event_time_s is the time of the event that follows, and
 * completed_steps counts the fmi2CompletedIntegratorStep calls (FMI 2.0: one after every
 * completed step of the integrator).
 * discard_depth_m > 0: fmi2GetDerivatives returns fmi2Discard at a trial state more than that
 * below the floor (outside the model's domain: the integrator must take a smaller step);
 * discard_at_s > 0: it returns fmi2Discard always from that time on.
 *
 * The FMU enforces the FMI 2.0 model-exchange state machine: a call in a mode that does not
 * allow it is logged as an error and returns fmi2Error, so a host that gets the sequence wrong
 * fails its run instead of computing something plausible.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#define FMI2_NO_BOOLEANS
#define FMI2_NO_STRINGS
#include "fmi2_test_fmu.h"

#define GUID "{3f9b2c61-8d4e-4a7b-b1c2-6e5d4f3a2b10}"

enum { VR_H, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_H0, VR_ACCEL, VR_PERIOD, VR_H_SAMPLED,
       VR_KICK, VR_FAIL_AT, VR_V0, VR_FLOOR, VR_NOMINAL_AFTER, VR_STEP_EVENT_AT,
       VR_STEP_EVENT_TIME, VR_DISCARD_DEPTH, VR_DISCARD_AT, N_REAL };
enum { VR_BOUNCES, VR_KICKS, VR_STOP_AFTER, VR_N_SAMPLES, VR_COMPLETED_STEPS, N_INT };
enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CT, M_TERMINATED };
static const char *MODE_NAMES[] = {"instantiated", "initialization", "event", "continuous-time",
                                   "terminated"};

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer i[N_INT];
    fmi2Real time_s;
    fmi2Integer kicks_applied;
    fmi2Real nominal;
    fmi2Boolean step_event_pending, step_event_asked;
    fmi2CallbackFunctions cb;
    fmi2String name;
    int mode;
} Ball;

static void log_error(Ball *b, const char *msg) {
    if (b->cb.logger) b->cb.logger(b->cb.componentEnvironment, b->name, fmi2Error, "error", msg);
}

/* fmi2Error unless the instance is in one of the modes of the mask (1 << mode) */
static fmi2Status allowed(Ball *b, const char *function, int mask) {
    return mode_allowed(&b->cb, b->name, MODE_NAMES, b->mode, function, mask);
}

#define PARAMETER_MODES (IN(M_INSTANTIATED) | IN(M_INIT))

static char *copy_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *c = malloc(n);
    if (c) memcpy(c, s, n);
    return c;
}

static double next_sample_s(const Ball *b) {
    return (double)(b->i[VR_N_SAMPLES] + 1) * b->r[VR_PERIOD];
}

static void derivatives(Ball *b) {
    b->r[VR_DER_H] = b->r[VR_V];
    b->r[VR_DER_V] = -b->r[VR_G] + b->r[VR_ACCEL];
}

/* ---------------------------------------------------------------- common functions */


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2ModelExchange || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Ball *b = calloc(1, sizeof(Ball));
    if (b == NULL) return NULL;
    b->cb = *cb;
    b->name = copy_string(name ? name : "");
    b->r[VR_G] = 9.81;
    b->r[VR_E] = 0.8;
    b->r[VR_H0] = 1.0;
    b->r[VR_KICK] = 1.0;
    b->r[VR_H] = b->r[VR_H_SAMPLED] = 1.0;
    b->nominal = 1.0;
    b->mode = M_INSTANTIATED;
    return b;
}

void fmi2FreeInstance(fmi2Component c) {
    Ball *b = c;
    if (b == NULL) return;
    free((void *)b->name);
    free(b);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    Ball *b = c;
    if (allowed(b, "fmi2SetupExperiment", IN(M_INSTANTIATED))) return fmi2Error;
    b->time_s = start;
    return fmi2OK;
}

static void initial_state(Ball *b) {
    b->r[VR_H] = b->r[VR_H_SAMPLED] = b->r[VR_H0];
    b->r[VR_V] = b->r[VR_V0];
    b->kicks_applied = b->i[VR_KICKS];
    derivatives(b);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Ball *b = c;
    if (allowed(b, "fmi2EnterInitializationMode", IN(M_INSTANTIATED))) return fmi2Error;
    if (!(b->r[VR_E] >= 0.0 && b->r[VR_E] <= 1.0)) {
        log_error(b, "e must be in [0, 1]");
        return fmi2Error;
    }
    b->mode = M_INIT;
    initial_state(b);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Ball *b = c;
    if (allowed(b, "fmi2ExitInitializationMode", IN(M_INIT))) return fmi2Error;
    initial_state(b);
    b->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Ball *b = c;
    if (allowed(b, "fmi2Terminate", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    b->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

/* ---------------------------------------------------------------- getters and setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Ball *b = c;
    if (b->mode == M_INIT) initial_state(b); /* the initial values follow the parameters */
    derivatives(b);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        v[k] = b->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Ball *b = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_INT) return fmi2Error;
        v[k] = b->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Ball *b = c;
    for (size_t k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_ACCEL: case VR_FLOOR:
            if (allowed(b, "fmi2SetReal(input)", PARAMETER_MODES | IN(M_EVENT) | IN(M_CT)))
                return fmi2Error;
            break;
        case VR_G: case VR_E: case VR_H0: case VR_PERIOD: case VR_KICK: case VR_FAIL_AT:
        case VR_V0: case VR_NOMINAL_AFTER: case VR_STEP_EVENT_AT: case VR_DISCARD_DEPTH:
        case VR_DISCARD_AT:
            if (allowed(b, "fmi2SetReal(parameter)", PARAMETER_MODES)) return fmi2Error;
            break;
        default:
            log_error(b, "fmi2SetReal: not an input or parameter");
            return fmi2Error;
        }
        b->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    Ball *b = c;
    for (size_t k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_KICKS: /* a discrete input: not in continuous-time mode (FMI 2.0, 3.2.3) */
            if (allowed(b, "fmi2SetInteger(kicks)", PARAMETER_MODES | IN(M_EVENT)))
                return fmi2Error;
            break;
        case VR_STOP_AFTER:
            if (allowed(b, "fmi2SetInteger(parameter)", PARAMETER_MODES)) return fmi2Error;
            break;
        default:
            log_error(b, "fmi2SetInteger: not an input or parameter");
            return fmi2Error;
        }
        b->i[vr[k]] = v[k];
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Ball *b = c;
    if (allowed(b, "fmi2EnterEventMode", IN(M_CT))) return fmi2Error;
    b->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Ball *b = c;
    if (allowed(b, "fmi2NewDiscreteStates", IN(M_EVENT))) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if (b->i[VR_KICKS] != b->kicks_applied) {
        b->r[VR_V] += (double)(b->i[VR_KICKS] - b->kicks_applied) * b->r[VR_KICK];
        b->kicks_applied = b->i[VR_KICKS];
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (b->r[VR_H] <= b->r[VR_FLOOR] && b->r[VR_V] < 0.0) {
        b->r[VR_H] = b->r[VR_FLOOR];
        b->r[VR_V] = -b->r[VR_E] * b->r[VR_V];
        b->i[VR_BOUNCES] += 1;
        info->valuesOfContinuousStatesChanged = fmi2True;
        if (b->r[VR_NOMINAL_AFTER] > 0.0 && b->nominal != b->r[VR_NOMINAL_AFTER]) {
            b->nominal = b->r[VR_NOMINAL_AFTER];
            info->nominalsOfContinuousStatesChanged = fmi2True;
        }
        if (b->i[VR_STOP_AFTER] > 0 && b->i[VR_BOUNCES] >= b->i[VR_STOP_AFTER])
            info->terminateSimulation = fmi2True;
    }
    if (b->step_event_pending) {
        b->r[VR_STEP_EVENT_TIME] = b->time_s;
        b->step_event_pending = fmi2False;
    }
    double period = b->r[VR_PERIOD];
    if (period > 0.0 && b->time_s >= next_sample_s(b) - 1e-12 * (1.0 + fabs(b->time_s))) {
        b->r[VR_H_SAMPLED] = b->r[VR_H];
        b->i[VR_N_SAMPLES] += 1;
    }
    info->nextEventTimeDefined = period > 0.0;
    info->nextEventTime = period > 0.0 ? next_sample_s(b) : 0.0;
    derivatives(b);
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Ball *b = c;
    if (allowed(b, "fmi2EnterContinuousTimeMode", IN(M_EVENT))) return fmi2Error;
    b->mode = M_CT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior,
                                       fmi2Boolean *enter_event_mode,
                                       fmi2Boolean *terminate_simulation) {
    (void)no_set_prior;
    Ball *b = c;
    if (allowed(b, "fmi2CompletedIntegratorStep", IN(M_CT))) return fmi2Error;
    b->i[VR_COMPLETED_STEPS] += 1;
    *enter_event_mode = fmi2False;
    *terminate_simulation = fmi2False;
    double at = b->r[VR_STEP_EVENT_AT];
    if (at > 0.0 && b->time_s >= at && !b->step_event_asked) {
        b->step_event_asked = b->step_event_pending = fmi2True;
        *enter_event_mode = fmi2True;
    }
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    Ball *b = c;
    if (allowed(b, "fmi2SetTime", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    b->time_s = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Ball *b = c;
    if (allowed(b, "fmi2SetContinuousStates", IN(M_CT))) return fmi2Error;
    if (nx != 2) return fmi2Error;
    b->r[VR_H] = x[0];
    b->r[VR_V] = x[1];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Ball *b = c;
    if (allowed(b, "fmi2GetDerivatives", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    if (nx != 2) return fmi2Error;
    double fail_at = b->r[VR_FAIL_AT];
    if (fail_at > 0.0 && b->time_s >= fail_at) {
        char msg[120];
        snprintf(msg, sizeof msg, "fail_at_s reached at t=%.9g s", b->time_s);
        log_error(b, msg);
        return fmi2Error;
    }
    double depth = b->r[VR_DISCARD_DEPTH], discard_at = b->r[VR_DISCARD_AT];
    if ((depth > 0.0 && b->r[VR_H] < b->r[VR_FLOOR] - depth)
        || (discard_at > 0.0 && b->time_s >= discard_at))
        return fmi2Discard;
    derivatives(b);
    dx[0] = b->r[VR_DER_H];
    dx[1] = b->r[VR_DER_V];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    Ball *b = c;
    if (allowed(b, "fmi2GetEventIndicators", IN(M_INIT) | IN(M_EVENT) | IN(M_CT)))
        return fmi2Error;
    if (nz != 1) return fmi2Error;
    z[0] = b->r[VR_H] - b->r[VR_FLOOR];
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Ball *b = c;
    if (nx != 2) return fmi2Error;
    x[0] = b->r[VR_H];
    x[1] = b->r[VR_V];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Ball *b = c;
    if (nx != 2) return fmi2Error;
    x[0] = x[1] = b->nominal;
    return fmi2OK;
}

/* ---------------------------------------------------------------- not supported */

#include "fmi2_state_unsupported.h"
