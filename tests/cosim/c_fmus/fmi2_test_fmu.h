/* What the FMI 2.0 C test FMUs share, included by their sources after fmi2Functions.h:
 * the version functions, debug logging (accepted, ignored), the mode check of the strict
 * FMUs, and, where a source defines FMI2_NO_BOOLEANS / FMI2_NO_STRINGS /
 * FMI2_NO_INTEGER_INPUTS before including it, the getters and setters of types it has none
 * of (fmi2OK for no values, else fmi2Error). Each FMU still exports every function itself:
 * this header is compiled into each one. */
#ifndef FMI2_TEST_FMU_H
#define FMI2_TEST_FMU_H

#include <stdio.h>

#define IN(m) (1 << (m))

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}

/* fmi2Error, logged as "<function> is not allowed in <mode> mode", unless the instance's
 * mode is one of those in mask (IN(mode) | ...) */
static inline fmi2Status mode_allowed(const fmi2CallbackFunctions *cb, fmi2String name,
                                      const char *const mode_names[], int mode,
                                      const char *function, int mask) {
    if (mask & IN(mode)) return fmi2OK;
    char msg[200];
    snprintf(msg, sizeof msg, "%s is not allowed in %s mode", function, mode_names[mode]);
    if (cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "error", msg);
    return fmi2Error;
}

#ifdef FMI2_NO_BOOLEANS
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
#endif

#ifdef FMI2_NO_STRINGS
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
#endif

#ifdef FMI2_NO_INTEGER_INPUTS
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
#endif

#endif
