/* Test FMU written in C (FMI 2.0 model exchange only): a static gain, y = gain u + offset.
 *
 * No continuous states and no event indicators: its output depends on its input directly
 * (direct feedthrough, declared in <ModelStructure>), so two of them connected in a cycle, or
 * one in a cycle with another feedthrough output, are an algebraic loop that a host must
 * solve. n_evaluations counts the fmi2GetReal calls of y after an input changed (how often
 * the host evaluated the loop).
 *
 * The FMU enforces the FMI 2.0 model-exchange state machine as cosimtest_ball does: a call in
 * a mode that does not allow it is logged as an error and returns fmi2Error; so does a
 * non-finite input.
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

#define GUID "{c2e81f4a-6d3b-4a09-8f17-3b5e9d0a7c42}"

enum { VR_U, VR_Y, VR_GAIN, VR_OFFSET, N_REAL };
enum { VR_N_EVALUATIONS, N_INT };
enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CT, M_TERMINATED };
static const char *MODE_NAMES[] = {"instantiated", "initialization", "event", "continuous-time",
                                   "terminated"};

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer i[N_INT];
    fmi2Boolean input_changed;
    fmi2CallbackFunctions cb;
    char *name;
    int mode;
} Gain;

static void log_error(Gain *s, const char *msg) {
    if (s->cb.logger) s->cb.logger(s->cb.componentEnvironment, s->name, fmi2Error, "error", msg);
}

static fmi2Status allowed(Gain *s, const char *function, int mask) {
    return mode_allowed(&s->cb, s->name, MODE_NAMES, s->mode, function, mask);
}

#define PARAMETER_MODES (IN(M_INSTANTIATED) | IN(M_INIT))
#define RUNNING (IN(M_INIT) | IN(M_EVENT) | IN(M_CT))

/* ---------------------------------------------------------------- common functions */


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2ModelExchange || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Gain *s = calloc(1, sizeof(Gain));
    if (s == NULL) return NULL;
    size_t n = strlen(name ? name : "") + 1;
    s->name = malloc(n);
    if (s->name == NULL) {
        free(s);
        return NULL;
    }
    memcpy(s->name, name ? name : "", n);
    s->cb = *cb;
    s->r[VR_GAIN] = 1.0;
    s->mode = M_INSTANTIATED;
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Gain *s = c;
    if (s == NULL) return;
    free(s->name);
    free(s);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)start; (void)stop_defined; (void)stop;
    return allowed(c, "fmi2SetupExperiment", IN(M_INSTANTIATED));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Gain *s = c;
    if (allowed(s, "fmi2EnterInitializationMode", IN(M_INSTANTIATED))) return fmi2Error;
    s->mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Gain *s = c;
    if (allowed(s, "fmi2ExitInitializationMode", IN(M_INIT))) return fmi2Error;
    s->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Gain *s = c;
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
    Gain *s = c;
    if (allowed(s, "fmi2GetReal", RUNNING | IN(M_TERMINATED))) return fmi2Error;
    s->r[VR_Y] = s->r[VR_GAIN] * s->r[VR_U] + s->r[VR_OFFSET];
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        if (vr[k] == VR_Y && s->input_changed) {
            s->i[VR_N_EVALUATIONS] += 1;
            s->input_changed = fmi2False;
        }
        v[k] = s->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Gain *s = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_INT) return fmi2Error;
        v[k] = s->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Gain *s = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == VR_U) {
            if (allowed(s, "fmi2SetReal(u)", PARAMETER_MODES | IN(M_EVENT) | IN(M_CT)))
                return fmi2Error;
            s->input_changed = fmi2True;
        } else if (vr[k] == VR_GAIN || vr[k] == VR_OFFSET) {
            if (allowed(s, "fmi2SetReal(parameter)", PARAMETER_MODES)) return fmi2Error;
        } else {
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
    Gain *s = c;
    if (allowed(s, "fmi2EnterEventMode", IN(M_CT))) return fmi2Error;
    s->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Gain *s = c;
    if (allowed(s, "fmi2NewDiscreteStates", IN(M_EVENT))) return fmi2Error;
    memset(info, 0, sizeof *info);
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Gain *s = c;
    if (allowed(s, "fmi2EnterContinuousTimeMode", IN(M_EVENT))) return fmi2Error;
    s->mode = M_CT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior,
                                       fmi2Boolean *enter_event_mode,
                                       fmi2Boolean *terminate_simulation) {
    (void)no_set_prior;
    if (allowed(c, "fmi2CompletedIntegratorStep", IN(M_CT))) return fmi2Error;
    *enter_event_mode = fmi2False;
    *terminate_simulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    (void)t;
    return allowed(c, "fmi2SetTime", IN(M_EVENT) | IN(M_CT));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x;
    if (allowed(c, "fmi2SetContinuousStates", IN(M_CT))) return fmi2Error;
    return nx == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    (void)dx;
    if (allowed(c, "fmi2GetDerivatives", IN(M_EVENT) | IN(M_CT))) return fmi2Error;
    return nx == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    (void)z;
    if (allowed(c, "fmi2GetEventIndicators", RUNNING)) return fmi2Error;
    return nz == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)c; (void)x;
    return nx == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)c; (void)x;
    return nx == 0 ? fmi2OK : fmi2Error;
}

/* ---------------------------------------------------------------- not supported */

#include "fmi2_state_unsupported.h"
