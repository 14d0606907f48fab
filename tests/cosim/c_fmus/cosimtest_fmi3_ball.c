/* Test FMU written in C (FMI 3.0 model exchange only, no Python): a bouncing ball, the FMI 3.0
 * port of cosimtest_ball.
 *
 *   h' = v,  v' = -g + accel_in      (states h_m, v_mps; accel_in_mps2 a continuous input)
 *
 * State event: one event indicator, floor_distance_m = h - floor (floor_m a continuous input,
 * 0 by default). When fmi3UpdateDiscreteStates finds h <= floor with v < 0 the ball bounces:
 * h = floor, v = -e v, bounces + 1 (valuesOfContinuousStatesChanged); a floor raised above a
 * falling ball bounces it at that event too.
 * Time events: with sample_period_s > 0, h_sampled_m takes the value of h at each
 * k * sample_period_s (k >= 1, nextEventTime) and n_samples counts them; while the Boolean
 * input hold_samples is true (a discrete input: not in continuous-time mode) a sample is
 * counted but h_sampled_m keeps its value.
 * Boolean output odd_bounces: whether bounces is odd (a discrete output).
 * Discrete input: raising the Int32 input kicks by n adds n * kick_mps to v in the
 * fmi3UpdateDiscreteStates of the event in which the host sets it (a discrete input can only be
 * set in initialization or event mode; kicks set before fmi3ExitInitializationMode are the
 * start and kick nothing).
 * completed_steps counts the fmi3CompletedIntegratorStep calls (needsCompletedIntegratorStep =
 * true); that function never asks for an event.
 *
 * Parameters (all fixed: settable before fmi3ExitInitializationMode only):
 *   g_mps2              gravity (9.81)
 *   e                   coefficient of restitution (0.8, in [0, 1])
 *   h0_m, v0_mps        initial height (1) and velocity (0)
 *   sample_period_s     period of the samples of h (0 = no samples, >= 0)
 *   stop_after_bounces  Int32: the event of that bounce returns terminateSimulation (0 = never)
 *   kick_mps            velocity added per kick (1)
 *   discard_at_s        from this time on fmi3GetContinuousStateDerivatives returns fmi3Discard
 *                       (FMI 3.0: it cannot evaluate there, a recoverable refusal; 0 = never)
 *
 * The FMU enforces the FMI 3.0 model-exchange state machine (instantiated, initialization mode,
 * event mode, continuous-time mode, terminated): a call in a mode that does not allow it is
 * logged (logMessage, status fmi3Error, whatever loggingOn says) and returns fmi3Error without
 * changing anything, so a host that gets the sequence wrong fails its run instead of computing
 * something plausible. In particular: fixed parameters only before fmi3ExitInitializationMode;
 * the discrete inputs (kicks, hold_samples) not in continuous-time mode; the continuous states
 * (fmi3SetFloat64 or fmi3SetContinuousStates) and fmi3CompletedIntegratorStep in
 * continuous-time mode only;
 * fmi3SetTime in event and continuous-time mode, never before the time of the last
 * fmi3EnterEventMode nor the second last fmi3CompletedIntegratorStep, nor past a defined stop
 * time; fmi3UpdateDiscreteStates in event mode only; fmi3EnterEventMode from continuous-time
 * mode, fmi3EnterContinuousTimeMode from event mode (not after terminateSimulation was
 * returned: the host must call fmi3Terminate); fmi3Terminate from event or continuous-time
 * mode, and not once the FMU returned fmi3Error (FMI 3.0: "fmi3FreeInstance or fmi3Reset must
 * be called" then; fmi3Reset clears it); fmi3GetNumberOfContinuousStates / EventIndicators in
 * instantiated and event mode (where FMI 3.0 lists them). Refused too: non-finite values, values outside a parameter's min/max,
 * array lengths that do not match, unknown value references and outputs or locals to set.
 * fmi3Reset returns to the instantiated mode with the start values.
 *
 * FMI 3.0 shares one value-reference space among all types. Every function of the standard is
 * exported (a host such as fmpy loads them all); those this FMU does not support return
 * fmi3Error (a get/set of a type without variables is fmi3OK only for no value references).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define TOKEN "{5d2e8a41-7b3c-4f19-a6d0-c4e2b8f17a35}"

enum { VR_TIME = 0, VR_H = 1, VR_DER_H = 2, VR_V = 3, VR_DER_V = 4, VR_G = 5, VR_E = 6,
       VR_H0 = 7, VR_V0 = 8, VR_PERIOD = 9, VR_STOP_AFTER = 10, VR_KICK = 11, VR_ACCEL = 12,
       VR_FLOOR = 13, VR_KICKS = 14, VR_BOUNCES = 15, VR_H_SAMPLED = 16, VR_N_SAMPLES = 17,
       VR_COMPLETED_STEPS = 18, VR_FLOOR_DISTANCE = 19, VR_ODD_BOUNCES = 20,
       VR_HOLD_SAMPLES = 21, VR_DISCARD_AT = 22 };
enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CT, M_TERMINATED };
static const char *MODE_NAMES[] = {"instantiated", "initialization", "event", "continuous-time",
                                   "terminated"};
#define IN(m) (1 << (m))
#define ANY_MODE (IN(M_INSTANTIATED) | IN(M_INIT) | IN(M_EVENT) | IN(M_CT) | IN(M_TERMINATED))
#define PARAMETER_MODES (IN(M_INSTANTIATED) | IN(M_INIT))
#define EVALUATION_MODES (IN(M_INIT) | IN(M_EVENT) | IN(M_CT) | IN(M_TERMINATED))
#define N_STATES 2
#define N_INDICATORS 1

typedef struct {
    /* parameters */
    double g, e, h0, v0, period, kick, discard_at;
    int stop_after;
    /* inputs */
    double accel, floor;
    int kicks;
    bool hold_samples;
    /* states and discrete variables */
    double time_s, h, v, h_sampled;
    int bounces, n_samples, completed_steps, kicks_applied;
    /* time bounds of fmi3SetTime */
    double event_time_s, cis_last_s, cis_second_last_s, stop_time_s;
    bool stop_time_defined, terminate_requested;
    bool errored; /* a call returned fmi3Error: only fmi3FreeInstance or fmi3Reset may follow */
    int mode;
    char *name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Ball;

/* every fmi3Error of an instance is returned after this (which marks the instance errored) */
static void log_error(Ball *b, const char *msg) {
    b->errored = true;
    if (b->log) {
        char text[300];
        snprintf(text, sizeof text, "%s: %s", b->name ? b->name : "", msg);
        b->log(b->env, fmi3Error, "error", text);
    }
}

/* fmi3Error (logged) unless the instance is in one of the modes of the mask (IN(mode) | ...) */
static fmi3Status allowed(Ball *b, const char *function, int mask) {
    if (mask & IN(b->mode)) return fmi3OK;
    char msg[200];
    snprintf(msg, sizeof msg, "%s is not allowed in %s mode", function, MODE_NAMES[b->mode]);
    log_error(b, msg);
    return fmi3Error;
}

static fmi3Status refuse(Ball *b, const char *function, const char *why) {
    char msg[240];
    snprintf(msg, sizeof msg, "%s: %s", function, why);
    log_error(b, msg);
    return fmi3Error;
}

static void defaults(Ball *b) {
    b->g = 9.81;
    b->e = 0.8;
    b->h0 = 1.0;
    b->v0 = 0.0;
    b->period = 0.0;
    b->kick = 1.0;
    b->discard_at = 0.0;
    b->stop_after = 0;
    b->accel = b->floor = 0.0;
    b->kicks = b->kicks_applied = 0;
    b->hold_samples = false;
    b->time_s = b->event_time_s = b->cis_last_s = b->cis_second_last_s = 0.0;
    b->stop_time_s = 0.0;
    b->stop_time_defined = b->terminate_requested = b->errored = false;
    b->h = b->h_sampled = b->h0;
    b->v = b->v0;
    b->bounces = b->n_samples = b->completed_steps = 0;
    b->mode = M_INSTANTIATED;
}

/* before fmi3ExitInitializationMode the initial values follow the parameters */
static void initial_state(Ball *b) {
    b->h = b->h_sampled = b->h0;
    b->v = b->v0;
    b->kicks_applied = b->kicks;
}

static double next_sample_s(const Ball *b) {
    return (double)(b->n_samples + 1) * b->period;
}

static fmi3Status check_length(Ball *b, const char *function, size_t n, size_t expected) {
    if (n == expected) return fmi3OK;
    char why[80];
    snprintf(why, sizeof why, "size %zu, expected %zu", n, expected);
    return refuse(b, function, why);
}

/* ---------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    (void)loggingOn; (void)nCategories; (void)categories;
    return instance ? fmi3OK : fmi3Error;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible; (void)loggingOn;
    const char *why = NULL;
    if (instantiationToken == NULL || strcmp(instantiationToken, TOKEN) != 0)
        why = "fmi3InstantiateModelExchange: wrong instantiationToken";
    else if (instanceName == NULL || instanceName[0] == '\0')
        why = "fmi3InstantiateModelExchange: instanceName must not be empty";
    if (why) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "error", why);
        return NULL;
    }
    Ball *b = calloc(1, sizeof(Ball));
    if (b == NULL) return NULL;
    size_t n = strlen(instanceName) + 1;
    b->name = malloc(n);
    if (b->name == NULL) {
        free(b);
        return NULL;
    }
    memcpy(b->name, instanceName, n);
    b->env = instanceEnvironment;
    b->log = logMessage;
    defaults(b);
    return b;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "error",
                               "fmi3InstantiateCoSimulation: a model-exchange-only FMU");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "error",
                               "fmi3InstantiateScheduledExecution: a model-exchange-only FMU");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Ball *b = instance;
    if (b == NULL) return;
    free(b->name);
    free(b);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance;
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3EnterInitializationMode", IN(M_INSTANTIATED))) return fmi3Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)))
        return refuse(b, "fmi3EnterInitializationMode", "startTime or stopTime not valid");
    b->time_s = b->event_time_s = b->cis_last_s = b->cis_second_last_s = startTime;
    b->stop_time_defined = stopTimeDefined;
    b->stop_time_s = stopTime;
    b->mode = M_INIT;
    initial_state(b);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3ExitInitializationMode", IN(M_INIT))) return fmi3Error;
    initial_state(b);
    b->mode = M_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3Terminate", IN(M_EVENT) | IN(M_CT))) return fmi3Error;
    if (b->errored)
        return refuse(b, "fmi3Terminate", "not allowed after fmi3Error (FMI 3.0: "
                      "fmi3FreeInstance or fmi3Reset)");
    b->mode = M_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    defaults(b);
    return fmi3OK;
}

/* ---------------------------------------------------------------- getters and setters */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (check_length(b, "fmi3GetFloat64", nValues, nvr)) return fmi3Error;
    if (b->mode == M_INSTANTIATED || b->mode == M_INIT) initial_state(b);
    for (size_t k = 0; k < nvr; k++) {
        switch (vr[k]) {
        case VR_TIME: values[k] = b->time_s; break;
        case VR_H: values[k] = b->h; break;
        case VR_DER_H: values[k] = b->v; break;
        case VR_V: values[k] = b->v; break;
        case VR_DER_V: values[k] = -b->g + b->accel; break;
        case VR_G: values[k] = b->g; break;
        case VR_E: values[k] = b->e; break;
        case VR_H0: values[k] = b->h0; break;
        case VR_V0: values[k] = b->v0; break;
        case VR_PERIOD: values[k] = b->period; break;
        case VR_KICK: values[k] = b->kick; break;
        case VR_DISCARD_AT: values[k] = b->discard_at; break;
        case VR_ACCEL: values[k] = b->accel; break;
        case VR_FLOOR: values[k] = b->floor; break;
        case VR_H_SAMPLED: values[k] = b->h_sampled; break;
        case VR_FLOOR_DISTANCE: values[k] = b->h - b->floor; break;
        default: return refuse(b, "fmi3GetFloat64", "not a Float64 variable");
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (check_length(b, "fmi3SetFloat64", nValues, nvr)) return fmi3Error;
    /* check everything first: a refused call changes nothing */
    for (size_t k = 0; k < nvr; k++) {
        double x = values[k];
        if (!isfinite(x)) return refuse(b, "fmi3SetFloat64", "not a finite value");
        switch (vr[k]) {
        case VR_ACCEL: case VR_FLOOR:
            if (allowed(b, "fmi3SetFloat64(continuous input)", ANY_MODE & ~IN(M_TERMINATED)))
                return fmi3Error;
            break;
        case VR_H: case VR_V: /* FMI 3.0: continuous states can be set in continuous-time mode */
            if (allowed(b, "fmi3SetFloat64(continuous state)", IN(M_CT))) return fmi3Error;
            break;
        case VR_G: case VR_E: case VR_H0: case VR_V0: case VR_PERIOD: case VR_KICK:
        case VR_DISCARD_AT:
            if (allowed(b, "fmi3SetFloat64(fixed parameter)", PARAMETER_MODES)) return fmi3Error;
            if (vr[k] == VR_E && !(x >= 0.0 && x <= 1.0))
                return refuse(b, "fmi3SetFloat64", "e must be in [0, 1]");
            if ((vr[k] == VR_PERIOD || vr[k] == VR_DISCARD_AT) && x < 0.0)
                return refuse(b, "fmi3SetFloat64", "sample_period_s and discard_at_s must be "
                              ">= 0");
            break;
        default:
            return refuse(b, "fmi3SetFloat64", "not a Float64 input, parameter or state");
        }
    }
    for (size_t k = 0; k < nvr; k++) {
        double x = values[k];
        switch (vr[k]) {
        case VR_ACCEL: b->accel = x; break;
        case VR_FLOOR: b->floor = x; break;
        case VR_H: b->h = x; break;
        case VR_V: b->v = x; break;
        case VR_G: b->g = x; break;
        case VR_E: b->e = x; break;
        case VR_H0: b->h0 = x; break;
        case VR_V0: b->v0 = x; break;
        case VR_PERIOD: b->period = x; break;
        case VR_KICK: b->kick = x; break;
        case VR_DISCARD_AT: b->discard_at = x; break;
        default: break;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (check_length(b, "fmi3GetInt32", nValues, nvr)) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) {
        switch (vr[k]) {
        case VR_STOP_AFTER: values[k] = b->stop_after; break;
        case VR_KICKS: values[k] = b->kicks; break;
        case VR_BOUNCES: values[k] = b->bounces; break;
        case VR_N_SAMPLES: values[k] = b->n_samples; break;
        case VR_COMPLETED_STEPS: values[k] = b->completed_steps; break;
        default: return refuse(b, "fmi3GetInt32", "not an Int32 variable");
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (check_length(b, "fmi3SetInt32", nValues, nvr)) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) {
        switch (vr[k]) {
        case VR_KICKS: /* a discrete input: initialization or event mode (not continuous-time) */
            if (allowed(b, "fmi3SetInt32(kicks)", PARAMETER_MODES | IN(M_EVENT)))
                return fmi3Error;
            break;
        case VR_STOP_AFTER:
            if (allowed(b, "fmi3SetInt32(fixed parameter)", PARAMETER_MODES)) return fmi3Error;
            if (values[k] < 0)
                return refuse(b, "fmi3SetInt32", "stop_after_bounces must be >= 0");
            break;
        default:
            return refuse(b, "fmi3SetInt32", "not an Int32 input or parameter");
        }
    }
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] == VR_KICKS) b->kicks = values[k];
        else b->stop_after = values[k];
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (check_length(b, "fmi3GetBoolean", nValues, nvr)) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) {
        switch (vr[k]) {
        case VR_ODD_BOUNCES: values[k] = b->bounces % 2 == 1; break;
        case VR_HOLD_SAMPLES: values[k] = b->hold_samples; break;
        default: return refuse(b, "fmi3GetBoolean", "not a Boolean variable");
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (check_length(b, "fmi3SetBoolean", nValues, nvr)) return fmi3Error;
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] != VR_HOLD_SAMPLES)
            return refuse(b, "fmi3SetBoolean", "not a Boolean input");
        /* a discrete input: initialization or event mode (not continuous-time) */
        if (allowed(b, "fmi3SetBoolean(hold_samples)", PARAMETER_MODES | IN(M_EVENT)))
            return fmi3Error;
    }
    for (size_t k = 0; k < nvr; k++) b->hold_samples = values[k];
    return fmi3OK;
}

/* ---------------------------------------------------------------- model exchange */

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3GetNumberOfContinuousStates", IN(M_INSTANTIATED) | IN(M_EVENT)))
        return fmi3Error;
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3GetNumberOfEventIndicators", IN(M_INSTANTIATED) | IN(M_EVENT)))
        return fmi3Error;
    *nEventIndicators = N_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3EnterEventMode", IN(M_CT))) return fmi3Error;
    b->event_time_s = b->time_s;
    b->mode = M_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3UpdateDiscreteStates", IN(M_EVENT))) return fmi3Error;
    *discreteStatesNeedUpdate = false;
    *terminateSimulation = false;
    *nominalsOfContinuousStatesChanged = false;
    *valuesOfContinuousStatesChanged = false;
    if (b->kicks != b->kicks_applied) {
        b->v += (double)(b->kicks - b->kicks_applied) * b->kick;
        b->kicks_applied = b->kicks;
        *valuesOfContinuousStatesChanged = true;
    }
    if (b->h <= b->floor && b->v < 0.0) {
        b->h = b->floor;
        b->v = -b->e * b->v;
        b->bounces += 1;
        *valuesOfContinuousStatesChanged = true;
        if (b->stop_after > 0 && b->bounces >= b->stop_after) *terminateSimulation = true;
    }
    double period = b->period;
    if (period > 0.0 && b->time_s >= next_sample_s(b) - 1e-12 * (1.0 + fabs(b->time_s))) {
        if (!b->hold_samples) b->h_sampled = b->h;
        b->n_samples += 1;
    }
    *nextEventTimeDefined = period > 0.0;
    *nextEventTime = period > 0.0 ? next_sample_s(b) : 0.0;
    if (*terminateSimulation) b->terminate_requested = true;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3EnterContinuousTimeMode", IN(M_EVENT))) return fmi3Error;
    if (b->terminate_requested)
        return refuse(b, "fmi3EnterContinuousTimeMode",
                      "fmi3UpdateDiscreteStates returned terminateSimulation: call fmi3Terminate");
    b->mode = M_CT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3CompletedIntegratorStep", IN(M_CT))) return fmi3Error;
    b->completed_steps += 1;
    b->cis_second_last_s = b->cis_last_s;
    b->cis_last_s = b->time_s;
    *enterEventMode = false;
    *terminateSimulation = false;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3SetTime", IN(M_EVENT) | IN(M_CT))) return fmi3Error;
    if (!isfinite(time)) return refuse(b, "fmi3SetTime", "not a finite time");
    double earliest = fmax(b->event_time_s, b->cis_second_last_s);
    if (time < earliest) {
        char why[160];
        snprintf(why, sizeof why, "t=%.17g s is before the last event or the second last "
                 "completed integrator step (%.17g s)", time, earliest);
        return refuse(b, "fmi3SetTime", why);
    }
    if (b->stop_time_defined && time > b->stop_time_s + 1e-9 * (1.0 + fabs(b->stop_time_s))) {
        char why[120];
        snprintf(why, sizeof why, "t=%.17g s is past the stop time %.17g s", time,
                 b->stop_time_s);
        return refuse(b, "fmi3SetTime", why);
    }
    b->time_s = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3SetContinuousStates", IN(M_CT))) return fmi3Error;
    if (check_length(b, "fmi3SetContinuousStates", nContinuousStates, N_STATES))
        return fmi3Error;
    if (!isfinite(continuousStates[0]) || !isfinite(continuousStates[1]))
        return refuse(b, "fmi3SetContinuousStates", "not a finite state");
    b->h = continuousStates[0];
    b->v = continuousStates[1];
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3GetContinuousStateDerivatives", EVALUATION_MODES)) return fmi3Error;
    if (check_length(b, "fmi3GetContinuousStateDerivatives", nContinuousStates, N_STATES))
        return fmi3Error;
    if (b->mode == M_INIT) initial_state(b);
    if (b->discard_at > 0.0 && b->time_s >= b->discard_at) return fmi3Discard;
    derivatives[0] = b->v;
    derivatives[1] = -b->g + b->accel;
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3GetEventIndicators", EVALUATION_MODES)) return fmi3Error;
    if (check_length(b, "fmi3GetEventIndicators", nEventIndicators, N_INDICATORS))
        return fmi3Error;
    if (b->mode == M_INIT) initial_state(b);
    eventIndicators[0] = b->h - b->floor;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3GetContinuousStates", EVALUATION_MODES)) return fmi3Error;
    if (check_length(b, "fmi3GetContinuousStates", nContinuousStates, N_STATES))
        return fmi3Error;
    if (b->mode == M_INIT) initial_state(b);
    continuousStates[0] = b->h;
    continuousStates[1] = b->v;
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (allowed(b, "fmi3GetNominalsOfContinuousStates", EVALUATION_MODES)) return fmi3Error;
    if (check_length(b, "fmi3GetNominalsOfContinuousStates", nContinuousStates, N_STATES))
        return fmi3Error;
    nominals[0] = nominals[1] = 1.0;
    return fmi3OK;
}

/* ---------------------------------------------------------------- not supported */

/* a get or set of a type this FMU has no variables of: fine for no value references */
static fmi3Status no_variables(fmi3Instance instance, const char *function, size_t nvr) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    return refuse(b, function, "no variables of this type");
}

static fmi3Status unsupported(fmi3Instance instance, const char *function) {
    Ball *b = instance;
    if (b == NULL) return fmi3Error;
    return refuse(b, function, "not supported by this FMU");
}

#define NO_GET(T, F) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[], \
                 size_t nValues) { \
        (void)vr; (void)values; (void)nValues; \
        return no_variables(instance, #F, nvr); \
    }
#define NO_SET(T, F) \
    fmi3Status F(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                 const T values[], size_t nValues) { \
        (void)vr; (void)values; (void)nValues; \
        return no_variables(instance, #F, nvr); \
    }

NO_GET(fmi3Float32, fmi3GetFloat32)
NO_GET(fmi3Int8, fmi3GetInt8)
NO_GET(fmi3UInt8, fmi3GetUInt8)
NO_GET(fmi3Int16, fmi3GetInt16)
NO_GET(fmi3UInt16, fmi3GetUInt16)
NO_GET(fmi3UInt32, fmi3GetUInt32)
NO_GET(fmi3Int64, fmi3GetInt64)
NO_GET(fmi3UInt64, fmi3GetUInt64)
NO_GET(fmi3String, fmi3GetString)
NO_SET(fmi3Float32, fmi3SetFloat32)
NO_SET(fmi3Int8, fmi3SetInt8)
NO_SET(fmi3UInt8, fmi3SetUInt8)
NO_SET(fmi3Int16, fmi3SetInt16)
NO_SET(fmi3UInt16, fmi3SetUInt16)
NO_SET(fmi3UInt32, fmi3SetUInt32)
NO_SET(fmi3Int64, fmi3SetInt64)
NO_SET(fmi3UInt64, fmi3SetUInt64)
NO_SET(fmi3String, fmi3SetString)

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues) { return no_variables(instance, "fmi3GetBinary", nValueReferences); }
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues) { return no_variables(instance, "fmi3SetBinary", nValueReferences); }
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[]) { return no_variables(instance, "fmi3GetClock", nValueReferences); }
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[]) { return no_variables(instance, "fmi3SetClock", nValueReferences); }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies) { return unsupported(instance, "fmi3GetNumberOfVariableDependencies"); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies) { return unsupported(instance, "fmi3GetVariableDependencies"); }
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) { return unsupported(instance, "fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) { return unsupported(instance, "fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) { return unsupported(instance, "fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) { return unsupported(instance, "fmi3SerializedFMUStateSize"); }
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) { return unsupported(instance, "fmi3SerializeFMUState"); }
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState) { return unsupported(instance, "fmi3DeserializeFMUState"); }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) { return unsupported(instance, "fmi3GetDirectionalDerivative"); }
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) { return unsupported(instance, "fmi3GetAdjointDerivative"); }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return unsupported(instance, "fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) { return unsupported(instance, "fmi3GetIntervalDecimal"); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) { return unsupported(instance, "fmi3GetIntervalFraction"); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]) { return unsupported(instance, "fmi3GetShiftDecimal"); }
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) { return unsupported(instance, "fmi3GetShiftFraction"); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]) { return unsupported(instance, "fmi3SetIntervalDecimal"); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) { return unsupported(instance, "fmi3SetIntervalFraction"); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]) { return unsupported(instance, "fmi3SetShiftDecimal"); }
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) { return unsupported(instance, "fmi3SetShiftFraction"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return unsupported(instance, "fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode"); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) { return unsupported(instance, "fmi3GetOutputDerivatives"); }
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentCommunicationPoint, fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) { return unsupported(instance, "fmi3DoStep"); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime) { return unsupported(instance, "fmi3ActivateModelPartition"); }
#pragma GCC diagnostic pop
