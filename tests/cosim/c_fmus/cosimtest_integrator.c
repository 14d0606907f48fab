/* Test FMU written in C (FMI 2.0 co-simulation): an exact integrator of an interpolated input,
 * and a polynomial source.
 *
 *   y(t) = integral of u from the start,   source(t) = offset + slope * t + curvature * t^2
 *
 * It declares canInterpolateInputs="true": over a communication step [t_c, t_c + h] the input
 * is u(t) = u_c + du * (t - t_c), with u_c the value and du the first derivative the host set
 * (fmi2SetRealInputDerivatives, order 1) before the step; without a derivative the input is
 * held (du = 0). The integral of that line is exact (u_c h + du h^2 / 2), so y tells a test
 * which line the host gave, with no integration error. u_end is the input at the step's end
 * as the FMU reconstructed it, du_seen the derivative of the last step and n_derivative_sets
 * counts the fmi2SetRealInputDerivatives calls.
 *
 * Strict: a derivative of any order but 1, of a variable other than the input u, a
 * non-finite one, or one set outside initialization and stepping is refused with fmi2Error
 * (logged). A derivative set before the step at t_c applies to that step only: the next step
 * holds the input unless the host sets a derivative again (the FMU resets it after each
 * doStep, so a host that stops setting derivatives is seen). fmi2GetRealOutputDerivatives
 * gives source's first and second derivatives (maxOutputDerivativeOrder="2").
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_test_fmu.h"

#define GUID "{5b0e2d4c-7a61-4f1b-9c3e-2d8a6b4f0c11}"

enum { VR_TIME, VR_U, VR_Y, VR_U_END, VR_DU_SEEN, VR_SOURCE, VR_OFFSET, VR_SLOPE,
       VR_CURVATURE, N_REAL };
enum { VR_N_DERIVATIVE_SETS = 0, N_INT };

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Integer i[N_INT];
    fmi2Real du;
    fmi2CallbackFunctions cb;
    char *name;
    int mode; /* 0 instantiated, 1 initialization, 2 stepping, 3 terminated, 4 error */
} Integ;

static void log_error(Integ *o, const char *msg) {
    if (o->cb.logger) o->cb.logger(o->cb.componentEnvironment, o->name, fmi2Error, "error", msg);
}

static fmi2Status refuse(Integ *o, const char *msg) {
    log_error(o, msg);
    o->mode = 4;
    return fmi2Error;
}

static void update_source(Integ *o) {
    double t = o->r[VR_TIME];
    o->r[VR_SOURCE] = o->r[VR_OFFSET] + o->r[VR_SLOPE] * t + o->r[VR_CURVATURE] * t * t;
}

/* ---------------------------------------------------------------- common functions */


fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    Integ *o = calloc(1, sizeof(Integ));
    if (o == NULL) return NULL;
    o->cb = *cb;
    size_t n = strlen(name ? name : "") + 1;
    o->name = malloc(n);
    if (o->name == NULL) {
        free(o);
        return NULL;
    }
    memcpy(o->name, name ? name : "", n);
    return o;
}

void fmi2FreeInstance(fmi2Component c) {
    Integ *o = c;
    if (o == NULL) return;
    free(o->name);
    free(o);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    Integ *o = c;
    if (o->mode != 0) return refuse(o, "fmi2SetupExperiment after instantiation");
    o->r[VR_TIME] = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Integ *o = c;
    if (o->mode != 0) return refuse(o, "fmi2EnterInitializationMode twice");
    o->mode = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Integ *o = c;
    if (o->mode != 1) return refuse(o, "fmi2ExitInitializationMode outside initialization");
    o->r[VR_U_END] = o->r[VR_U];
    update_source(o);
    o->mode = 2;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Integ *o = c;
    if (o->mode != 2) return refuse(o, "fmi2Terminate outside stepping");
    o->mode = 3;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

/* ---------------------------------------------------------------- getters and setters */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Integ *o = c;
    if (o->mode == 0) return refuse(o, "fmi2GetReal before initialization");
    if (o->mode == 1) update_source(o); /* the initial source follows its parameters */
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return refuse(o, "fmi2GetReal: unknown value reference");
        v[k] = o->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Integ *o = c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_INT) return refuse(o, "fmi2GetInteger: unknown value reference");
        v[k] = o->i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    (void)vr; (void)v;
    return n ? refuse(c, "fmi2GetBoolean: the FMU has no Boolean") : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    (void)vr; (void)v;
    return n ? refuse(c, "fmi2GetString: the FMU has no String") : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Integ *o = c;
    for (size_t k = 0; k < n; k++) {
        int parameter = vr[k] == VR_OFFSET || vr[k] == VR_SLOPE || vr[k] == VR_CURVATURE;
        if (vr[k] != VR_U && !parameter)
            return refuse(o, "fmi2SetReal: not an input or parameter");
        if (parameter && o->mode >= 2)
            return refuse(o, "fmi2SetReal: a fixed parameter cannot change after initialization");
        if (o->mode > 2) return refuse(o, "fmi2SetReal after termination");
        o->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    (void)vr; (void)v;
    return n ? refuse(c, "fmi2SetInteger: the FMU has no Integer input") : fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    (void)vr; (void)v;
    return n ? refuse(c, "fmi2SetBoolean: the FMU has no Boolean") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    (void)vr; (void)v;
    return n ? refuse(c, "fmi2SetString: the FMU has no String") : fmi2OK;
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    Integ *o = c;
    if (o->mode != 1 && o->mode != 2)
        return refuse(o, "fmi2SetRealInputDerivatives outside initialization and stepping");
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_U) return refuse(o, "fmi2SetRealInputDerivatives: not the input u");
        if (order[k] != 1) {
            char msg[96];
            snprintf(msg, sizeof msg, "fmi2SetRealInputDerivatives: order %d (only 1 is "
                     "supported)", (int)order[k]);
            return refuse(o, msg);
        }
        if (!isfinite(v[k])) return refuse(o, "fmi2SetRealInputDerivatives: not finite");
        o->du = v[k];
    }
    o->i[VR_N_DERIVATIVE_SETS] += 1;
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    Integ *o = c;
    double t = o->r[VR_TIME];
    for (size_t k = 0; k < n; k++) {
        if (vr[k] != VR_SOURCE || order[k] < 1 || order[k] > 2)
            return refuse(o, "fmi2GetRealOutputDerivatives: source, order 1 or 2 only");
        v[k] = order[k] == 1 ? o->r[VR_SLOPE] + 2.0 * o->r[VR_CURVATURE] * t
                             : 2.0 * o->r[VR_CURVATURE];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void)no_prior;
    Integ *o = c;
    if (o->mode != 2) return refuse(o, "fmi2DoStep outside the stepping mode");
    if (!(h > 0.0)) return refuse(o, "fmi2DoStep: the step must be > 0");
    if (fabs(t - o->r[VR_TIME]) > 1e-9 * (1.0 + fabs(t)))
        return refuse(o, "fmi2DoStep: the communication point is not the FMU's time");
    double u = o->r[VR_U];
    o->r[VR_Y] += u * h + 0.5 * o->du * h * h;
    o->r[VR_U_END] = u + o->du * h;
    o->r[VR_DU_SEEN] = o->du;
    o->du = 0.0;
    o->r[VR_TIME] = t + h;
    update_source(o);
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
    Integ *o = c;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = o->r[VR_TIME];
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v;
    return fmi2Discard;
}

/* ---------------------------------------------------------------- not supported */

#include "fmi2_state_unsupported.h"
