/* Test FMU in C (FMI 2.0, no Python): a clock that ticks at time events. No continuous
 * states and no event indicators: the host's integrator has nothing to integrate.
 *
 * Ticks at t_n = first_tick_s + n * period_s (n = 0, 1, ...): ticks + 1, odd flips, held_mm
 * takes the input u_mm, last_tick_s the model's time. A tick happens only when the host's
 * time has reached the requested time (time >= nextEventTime, no tolerance), as FMI 2.0 asks
 * the host to enter event mode at time = nextEventTime. The Boolean input enable (a discrete
 * input) stops the counting while false.
 *
 * next_mode: 0 nextEventTime = first_tick_s + n * period_s; 1 the same, accumulated
 * (next += period_s); 2 nextEventTime = the current time (never advancing); 3 a time in the
 * past (the current time - period_s).
 * Requests: terminate_at_tick > 0 ends the simulation in the event of that tick;
 * endless_iteration keeps newDiscreteStatesNeeded true; cis_event_at_s > 0 makes
 * fmi2CompletedIntegratorStep ask for one event at or after that time, cis_terminate_at_s > 0
 * makes it ask to terminate; fail_function (1 fmi2SetTime, 2 fmi2EnterEventMode,
 * 3 fmi2NewDiscreteStates, 4 fmi2CompletedIntegratorStep, 5 fmi2EnterContinuousTimeMode,
 * 6 fmi2GetReal) returns fmi2Error from fail_at_s on.
 * trace_file (a String parameter): fmi2Terminate and fmi2FreeInstance append a line to it,
 * so a test sees that the host ended the instance properly.
 *
 * Also a co-simulation FMU (fmi2DoStep ticks inside the step), so one binary serves both
 * interfaces of a model description that has both; the output interface_kind says which
 * one was instantiated (1 model exchange, 2 co-simulation).
 *
 * Like cosimtest_ball, it refuses every call its FMI 2.0 mode does not allow, a time set
 * before the last event, and one past the stop time of fmi2SetupExperiment (FMI 2.0: "if the
 * environment tries to compute past stopTime the FMU has to return fmi2Error").
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_test_fmu.h"

#define GUID "{b6a1f0d2-5c3e-4e8f-9a7b-2d4c6e8f0a13}"

enum { R_PERIOD, R_FIRST, R_U, R_HELD, R_LAST_TICK, R_FAIL_AT, R_CIS_TERMINATE_AT,
       R_CIS_EVENT_AT, N_REAL };
enum { I_TICKS, I_FAIL_FUNCTION, I_TERMINATE_AT_TICK, I_NEXT_MODE, I_ENDLESS, I_INTERFACE,
       I_STEP_EVENTS, N_INT };
enum { B_ODD, B_ENABLE, N_BOOL };
enum { S_TRACE, N_STRING };
enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CT, M_STEP, M_TERMINATED };
enum { F_NONE, F_SET_TIME, F_ENTER_EVENT, F_NEW_DISCRETE, F_COMPLETED, F_ENTER_CT, F_GET_REAL };
static const char *MODE_NAMES[] = {"instantiated", "initialization", "event", "continuous-time",
                                   "step", "terminated"};
static const char *FUNCTION_NAMES[] = {"", "fmi2SetTime", "fmi2EnterEventMode",
                                       "fmi2NewDiscreteStates", "fmi2CompletedIntegratorStep",
                                       "fmi2EnterContinuousTimeMode", "fmi2GetReal"};

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer i[N_INT];
    fmi2Boolean b[N_BOOL];
    char *trace;
    fmi2Real time_s;
    fmi2Real event_time_s; /* the last event's time: the host may not go back before it */
    fmi2Real next_s;       /* next_mode 1: the accumulated next tick time */
    fmi2Boolean stop_defined;
    fmi2Real stop_s;
    fmi2Boolean cis_event_done;
    fmi2CallbackFunctions cb;
    char *name;
    int mode;
} Clock;

static void log_msg(Clock *c, fmi2Status status, const char *msg) {
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, status,
                     status == fmi2OK ? "info" : "error", msg);
}

static fmi2Status allowed(Clock *c, const char *function, int mask) {
    return mode_allowed(&c->cb, c->name, MODE_NAMES, c->mode, function, mask);
}

/* fmi2Error when fail_function names this function and the time has reached fail_at_s */
static fmi2Status injected(Clock *c, int function, double t_s) {
    if (c->i[I_FAIL_FUNCTION] != function || t_s < c->r[R_FAIL_AT]) return fmi2OK;
    char msg[200];
    snprintf(msg, sizeof msg, "%s fails on request at t=%.17g s", FUNCTION_NAMES[function], t_s);
    log_msg(c, fmi2Error, msg);
    return fmi2Error;
}

static void trace(Clock *c, const char *line) {
    if (c->trace == NULL || c->trace[0] == '\0') return;
    FILE *f = fopen(c->trace, "a");
    if (f == NULL) return;
    fprintf(f, "%s %s\n", line, MODE_NAMES[c->mode]);
    fclose(f);
}

#define PARAMETER_MODES (IN(M_INSTANTIATED) | IN(M_INIT))
#define RUNNING (IN(M_EVENT) | IN(M_CT) | IN(M_STEP))

static char *copy_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *p = malloc(n);
    if (p) memcpy(p, s, n);
    return p;
}

static double scheduled_s(const Clock *c) {
    return c->r[R_FIRST] + (double)c->i[I_TICKS] * c->r[R_PERIOD];
}

/* The tick time the clock waits for (next_mode 0 and 1) */
static double due_s(const Clock *c) {
    return c->i[I_NEXT_MODE] == 1 ? c->next_s : scheduled_s(c);
}

static void tick(Clock *c) {
    if (c->b[B_ENABLE]) {
        c->i[I_TICKS] += 1;
        c->b[B_ODD] = c->i[I_TICKS] % 2;
    } else {
        c->r[R_FIRST] += c->r[R_PERIOD]; /* a skipped tick: the schedule moves on */
    }
    c->next_s += c->r[R_PERIOD];
    c->r[R_HELD] = c->r[R_U];
    c->r[R_LAST_TICK] = c->time_s;
}

/* ---------------------------------------------------------------- common functions */


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Clock *c = calloc(1, sizeof(Clock));
    if (c == NULL) return NULL;
    c->cb = *cb;
    c->name = copy_string(name ? name : "");
    c->trace = copy_string("");
    c->r[R_PERIOD] = 0.1;
    c->r[R_FIRST] = 0.1;
    c->b[B_ENABLE] = fmi2True;
    c->i[I_INTERFACE] = type == fmi2ModelExchange ? 1 : 2;
    c->mode = M_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Clock *c = comp;
    if (c == NULL) return;
    trace(c, "free");
    free(c->name);
    free(c->trace);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol;
    Clock *c = comp;
    if (allowed(c, "fmi2SetupExperiment", IN(M_INSTANTIATED))) return fmi2Error;
    c->time_s = c->event_time_s = start;
    c->stop_defined = stop_defined;
    c->stop_s = stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Clock *c = comp;
    if (allowed(c, "fmi2EnterInitializationMode", IN(M_INSTANTIATED))) return fmi2Error;
    if (!(c->r[R_PERIOD] > 0.0)) {
        log_msg(c, fmi2Error, "period_s must be > 0");
        return fmi2Error;
    }
    c->mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Clock *c = comp;
    if (allowed(c, "fmi2ExitInitializationMode", IN(M_INIT))) return fmi2Error;
    c->next_s = c->r[R_FIRST];
    c->r[R_HELD] = c->r[R_U];
    c->mode = c->i[I_INTERFACE] == 1 ? M_EVENT : M_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Clock *c = comp;
    trace(c, "terminate");
    if (allowed(c, "fmi2Terminate", RUNNING)) return fmi2Error;
    c->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    (void)comp;
    return fmi2Error;
}

/* ---------------------------------------------------------------- getters and setters */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                       fmi2Real v[]) {
    Clock *c = comp;
    if (injected(c, F_GET_REAL, c->time_s)) return fmi2Error;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        v[k] = c->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_INT) return fmi2Error;
        v[k] = c->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_BOOL) return fmi2Error;
        v[k] = c->b[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != S_TRACE) return fmi2Error;
        v[k] = c->trace;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        switch (vr[k]) {
        case R_U: /* a continuous input: also in continuous-time and step mode */
            if (allowed(c, "fmi2SetReal(u_mm)", PARAMETER_MODES | RUNNING)) return fmi2Error;
            break;
        case R_PERIOD: case R_FIRST: case R_FAIL_AT: case R_CIS_TERMINATE_AT:
        case R_CIS_EVENT_AT:
            if (allowed(c, "fmi2SetReal(parameter)", PARAMETER_MODES)) return fmi2Error;
            break;
        default:
            log_msg(c, fmi2Error, "fmi2SetReal: not an input or parameter");
            return fmi2Error;
        }
        c->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        switch (vr[k]) {
        case I_FAIL_FUNCTION: case I_TERMINATE_AT_TICK: case I_NEXT_MODE: case I_ENDLESS:
            if (allowed(c, "fmi2SetInteger(parameter)", PARAMETER_MODES)) return fmi2Error;
            break;
        default:
            log_msg(c, fmi2Error, "fmi2SetInteger: not a parameter");
            return fmi2Error;
        }
        c->i[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != B_ENABLE) {
            log_msg(c, fmi2Error, "fmi2SetBoolean: not an input");
            return fmi2Error;
        }
        /* a discrete input: not in continuous-time mode (FMI 2.0, 3.2.3) */
        if (allowed(c, "fmi2SetBoolean(enable)", PARAMETER_MODES | IN(M_EVENT) | IN(M_STEP)))
            return fmi2Error;
        c->b[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    Clock *c = comp;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != S_TRACE || allowed(c, "fmi2SetString(parameter)", PARAMETER_MODES))
            return fmi2Error;
        free(c->trace);
        c->trace = copy_string(v[k] ? v[k] : "");
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Clock *c = comp;
    if (allowed(c, "fmi2EnterEventMode", IN(M_CT))) return fmi2Error;
    if (injected(c, F_ENTER_EVENT, c->time_s)) return fmi2Error;
    c->mode = M_EVENT;
    c->event_time_s = c->time_s;
    return fmi2OK;
}

/* One event iteration at the current time: a due tick, and what comes next */
static void discrete_update(Clock *c, fmi2EventInfo *info) {
    int mode = c->i[I_NEXT_MODE];
    info->newDiscreteStatesNeeded = c->i[I_ENDLESS] ? fmi2True : fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    if ((mode == 0 || mode == 1) && c->time_s >= due_s(c)) {
        tick(c);
        if (c->i[I_TERMINATE_AT_TICK] > 0 && c->i[I_TICKS] >= c->i[I_TERMINATE_AT_TICK])
            info->terminateSimulation = fmi2True;
    }
    info->nextEventTimeDefined = fmi2True;
    info->nextEventTime = mode == 2 ? c->time_s
                          : mode == 3 ? c->time_s - c->r[R_PERIOD] : due_s(c);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Clock *c = comp;
    if (allowed(c, "fmi2NewDiscreteStates", IN(M_EVENT))) return fmi2Error;
    if (injected(c, F_NEW_DISCRETE, c->time_s)) return fmi2Error;
    discrete_update(c, info);
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Clock *c = comp;
    if (allowed(c, "fmi2EnterContinuousTimeMode", IN(M_EVENT))) return fmi2Error;
    if (injected(c, F_ENTER_CT, c->time_s)) return fmi2Error;
    c->mode = M_CT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean no_set_prior,
                                       fmi2Boolean *enter_event_mode,
                                       fmi2Boolean *terminate_simulation) {
    (void)no_set_prior;
    Clock *c = comp;
    if (allowed(c, "fmi2CompletedIntegratorStep", IN(M_CT))) return fmi2Error;
    if (injected(c, F_COMPLETED, c->time_s)) return fmi2Error;
    double event_at = c->r[R_CIS_EVENT_AT], terminate_at = c->r[R_CIS_TERMINATE_AT];
    *enter_event_mode = fmi2False;
    if (event_at > 0.0 && c->time_s >= event_at && !c->cis_event_done) {
        *enter_event_mode = fmi2True;
        c->cis_event_done = fmi2True;
        c->i[I_STEP_EVENTS] += 1;
    }
    *terminate_simulation = terminate_at > 0.0 && c->time_s >= terminate_at;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real t) {
    Clock *c = comp;
    if (allowed(c, "fmi2SetTime", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    if (injected(c, F_SET_TIME, t)) return fmi2Error;
    if (t < c->event_time_s) {
        char msg[200];
        snprintf(msg, sizeof msg, "fmi2SetTime(%.17g) is before the last event at %.17g s", t,
                 c->event_time_s);
        log_msg(c, fmi2Error, msg);
        return fmi2Error;
    }
    if (c->stop_defined && t > c->stop_s) {
        char msg[200];
        snprintf(msg, sizeof msg, "fmi2SetTime(%.17g) is past the stop time %.17g s", t,
                 c->stop_s);
        log_msg(c, fmi2Error, msg);
        return fmi2Error;
    }
    c->time_s = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Clock *c = comp;
    (void)x;
    if (allowed(c, "fmi2SetContinuousStates", IN(M_CT))) return fmi2Error;
    return nx == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    (void)comp; (void)dx;
    return nx == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t nz) {
    (void)comp; (void)z;
    return nz == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    (void)comp; (void)x;
    return nx == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    (void)comp; (void)x;
    return nx == 0 ? fmi2OK : fmi2Error;
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    (void)no_set_prior;
    Clock *c = comp;
    if (allowed(c, "fmi2DoStep", IN(M_STEP))) return fmi2Error;
    fmi2EventInfo info;
    int mode = c->i[I_NEXT_MODE];
    if (mode == 2 || mode == 3) return fmi2Error;
    while (due_s(c) <= t + h) {
        c->time_s = due_s(c) > t ? due_s(c) : t;
        discrete_update(c, &info);
    }
    c->time_s = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) { (void)comp; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *v) {
    (void)comp; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *v) {
    (void)comp; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *v) {
    (void)comp; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)comp; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *v) {
    (void)comp; (void)s; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real v[]) {
    (void)comp; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[], fmi2Real v[]) {
    (void)comp; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}

/* ---------------------------------------------------------------- not supported */

#include "fmi2_state_unsupported.h"
