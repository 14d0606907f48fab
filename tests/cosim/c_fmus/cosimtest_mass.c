/* Test FMU written in C (FMI 2.0 model exchange only): one mass of a chain of masses and
 * springs, for strongly coupled groups of model-exchange components.
 *
 *   m x'' = -k_ground (x - ground_offset) - c v + k_coupling (x_other - x) + force_in
 *
 * x_other_m (continuous Real input) is the position of the neighbour the coupling spring
 * goes to; force_in_N (continuous Real input) an external force. Outputs: the states x_m and
 * v_mps (they do not depend on the inputs: dependencies name the state only), and
 * spring_force_N = k_coupling (x_other - x), which does (direct feedthrough from x_other_m):
 * connected to another mass's force_in_N it makes that one feel the spring.
 * ground_offset_m is a discrete Real input (set before or during initialization and in event
 * mode only): where the ground spring is anchored.
 *
 * State event: with wall_m set (below 1e300), the mass bounces off a wall at x = wall_m
 * (event indicator wall_m - x; v = -e v when it reaches the wall moving towards it) and
 * bounces counts them. Time event: with kick_period_s > 0, kick_N_s is added to m v (an
 * impulse) at each k * kick_period_s (k >= 1) and kicks counts them.
 *
 * The FMU enforces the FMI 2.0 model-exchange state machine as cosimtest_ball does: a call in
 * a mode that does not allow it is logged as an error and returns fmi2Error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#define FMI2_NO_BOOLEANS
#define FMI2_NO_STRINGS
#define FMI2_NO_INTEGER_INPUTS
#include "fmi2_test_fmu.h"

#define GUID "{9a4c1e70-3b2d-4f86-a1e5-7c0d2b9f4e21}"

enum { VR_X, VR_DER_X, VR_V, VR_DER_V, VR_M, VR_K_GROUND, VR_K_COUPLING, VR_C, VR_X0, VR_V0,
       VR_X_OTHER, VR_FORCE_IN, VR_SPRING_FORCE, VR_WALL, VR_E, VR_KICK_PERIOD, VR_KICK,
       VR_GROUND_OFFSET, N_REAL };
enum { VR_BOUNCES, VR_KICKS, N_INT };
enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CT, M_TERMINATED };
static const char *MODE_NAMES[] = {"instantiated", "initialization", "event", "continuous-time",
                                   "terminated"};

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer i[N_INT];
    fmi2Real time_s;
    fmi2CallbackFunctions cb;
    char *name;
    int mode;
} Mass;

static void log_error(Mass *s, const char *msg) {
    if (s->cb.logger) s->cb.logger(s->cb.componentEnvironment, s->name, fmi2Error, "error", msg);
}

static fmi2Status allowed(Mass *s, const char *function, int mask) {
    return mode_allowed(&s->cb, s->name, MODE_NAMES, s->mode, function, mask);
}

#define PARAMETER_MODES (IN(M_INSTANTIATED) | IN(M_INIT))

static double next_kick_s(const Mass *s) {
    return (double)(s->i[VR_KICKS] + 1) * s->r[VR_KICK_PERIOD];
}

static void evaluate(Mass *s) {
    double x = s->r[VR_X], v = s->r[VR_V];
    s->r[VR_SPRING_FORCE] = s->r[VR_K_COUPLING] * (s->r[VR_X_OTHER] - x);
    s->r[VR_DER_X] = v;
    s->r[VR_DER_V] = (-s->r[VR_K_GROUND] * (x - s->r[VR_GROUND_OFFSET]) - s->r[VR_C] * v
                      + s->r[VR_SPRING_FORCE]
                      + s->r[VR_FORCE_IN]) / s->r[VR_M];
}

/* ---------------------------------------------------------------- common functions */


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2ModelExchange || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Mass *s = calloc(1, sizeof(Mass));
    if (s == NULL) return NULL;
    size_t n = strlen(name ? name : "") + 1;
    s->name = malloc(n);
    if (s->name == NULL) {
        free(s);
        return NULL;
    }
    memcpy(s->name, name ? name : "", n);
    s->cb = *cb;
    s->r[VR_M] = 1.0;
    s->r[VR_K_GROUND] = 100.0;
    s->r[VR_WALL] = 1e300;
    s->r[VR_E] = 0.8;
    s->r[VR_KICK] = 1.0;
    s->mode = M_INSTANTIATED;
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Mass *s = c;
    if (s == NULL) return;
    free(s->name);
    free(s);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    Mass *s = c;
    if (allowed(s, "fmi2SetupExperiment", IN(M_INSTANTIATED))) return fmi2Error;
    s->time_s = start;
    return fmi2OK;
}

static void initial_state(Mass *s) {
    s->r[VR_X] = s->r[VR_X0];
    s->r[VR_V] = s->r[VR_V0];
    evaluate(s);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Mass *s = c;
    if (allowed(s, "fmi2EnterInitializationMode", IN(M_INSTANTIATED))) return fmi2Error;
    if (!(s->r[VR_M] > 0.0)) {
        log_error(s, "m_kg must be > 0");
        return fmi2Error;
    }
    s->mode = M_INIT;
    initial_state(s);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Mass *s = c;
    if (allowed(s, "fmi2ExitInitializationMode", IN(M_INIT))) return fmi2Error;
    initial_state(s);
    s->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Mass *s = c;
    if (allowed(s, "fmi2Terminate", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    s->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

/* ---------------------------------------------------------------- getters and setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Mass *s = c;
    if (allowed(s, "fmi2GetReal", IN(M_INIT) | IN(M_EVENT) | IN(M_CT) | IN(M_TERMINATED)))
        return fmi2Error;
    if (s->mode == M_INIT) initial_state(s); /* the initial values follow the parameters */
    evaluate(s);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        v[k] = s->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Mass *s = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_INT) return fmi2Error;
        v[k] = s->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Mass *s = c;
    for (size_t k = 0; k < n; k++) {
        switch (vr[k]) {
        case VR_X_OTHER: case VR_FORCE_IN:
            if (allowed(s, "fmi2SetReal(input)", PARAMETER_MODES | IN(M_EVENT) | IN(M_CT)))
                return fmi2Error;
            break;
        case VR_GROUND_OFFSET: /* a discrete input: not in continuous-time mode */
            if (allowed(s, "fmi2SetReal(ground_offset_m)", PARAMETER_MODES | IN(M_EVENT)))
                return fmi2Error;
            break;
        case VR_M: case VR_K_GROUND: case VR_K_COUPLING: case VR_C: case VR_X0: case VR_V0:
        case VR_WALL: case VR_E: case VR_KICK_PERIOD: case VR_KICK:
            if (allowed(s, "fmi2SetReal(parameter)", PARAMETER_MODES)) return fmi2Error;
            break;
        default:
            log_error(s, "fmi2SetReal: not an input or parameter");
            return fmi2Error;
        }
        if (!isfinite(v[k])) {
            log_error(s, "fmi2SetReal: not finite");
            return fmi2Error;
        }
        s->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Mass *s = c;
    if (allowed(s, "fmi2EnterEventMode", IN(M_CT))) return fmi2Error;
    s->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Mass *s = c;
    if (allowed(s, "fmi2NewDiscreteStates", IN(M_EVENT))) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if (s->r[VR_X] >= s->r[VR_WALL] && s->r[VR_V] > 0.0) {
        s->r[VR_X] = s->r[VR_WALL];
        s->r[VR_V] = -s->r[VR_E] * s->r[VR_V];
        s->i[VR_BOUNCES] += 1;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    double period = s->r[VR_KICK_PERIOD];
    if (period > 0.0 && s->time_s >= next_kick_s(s) - 1e-12 * (1.0 + fabs(s->time_s))) {
        s->r[VR_V] += s->r[VR_KICK] / s->r[VR_M];
        s->i[VR_KICKS] += 1;
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    info->nextEventTimeDefined = period > 0.0;
    info->nextEventTime = period > 0.0 ? next_kick_s(s) : 0.0;
    evaluate(s);
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Mass *s = c;
    if (allowed(s, "fmi2EnterContinuousTimeMode", IN(M_EVENT))) return fmi2Error;
    s->mode = M_CT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior,
                                       fmi2Boolean *enter_event_mode,
                                       fmi2Boolean *terminate_simulation) {
    (void)no_set_prior;
    Mass *s = c;
    if (allowed(s, "fmi2CompletedIntegratorStep", IN(M_CT))) return fmi2Error;
    *enter_event_mode = fmi2False;
    *terminate_simulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    Mass *s = c;
    if (allowed(s, "fmi2SetTime", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    s->time_s = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Mass *s = c;
    if (allowed(s, "fmi2SetContinuousStates", IN(M_CT))) return fmi2Error;
    if (nx != 2) return fmi2Error;
    s->r[VR_X] = x[0];
    s->r[VR_V] = x[1];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Mass *s = c;
    if (allowed(s, "fmi2GetDerivatives", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    if (nx != 2) return fmi2Error;
    evaluate(s);
    dx[0] = s->r[VR_DER_X];
    dx[1] = s->r[VR_DER_V];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    Mass *s = c;
    if (allowed(s, "fmi2GetEventIndicators", IN(M_INIT) | IN(M_EVENT) | IN(M_CT)))
        return fmi2Error;
    if (nz != 1) return fmi2Error;
    z[0] = s->r[VR_WALL] - s->r[VR_X];
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Mass *s = c;
    if (nx != 2) return fmi2Error;
    x[0] = s->r[VR_X];
    x[1] = s->r[VR_V];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)c;
    if (nx != 2) return fmi2Error;
    x[0] = x[1] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- not supported */

#include "fmi2_state_unsupported.h"
