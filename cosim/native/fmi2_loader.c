/* The FMI 2.0 co-simulation binary of an albedo-cosim FMU: finds a Python (loader.c), then
 * forwards every FMI 2.0 function to pythonfmu's binary beside it.
 *
 * The types below are those of the FMI 2.0 standard (fmi2TypesPlatform.h, fmi2FunctionTypes.h),
 * written out for the functions a co-simulation FMU exports. */
#include "loader.h"

#include <stdio.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum {
    fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
} fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* Every function that takes an instance and returns an fmi2Status: name, parameters, arguments. */
#define FMI2_FORWARDED(X)                                                                        \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]),  \
      (c, on, n, cat))                                                                           \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,  \
                            fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop),            \
      (c, tolerance_defined, tolerance, start, stop_defined, stop))                              \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c))                                       \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c))                                        \
    X(fmi2Terminate, (fmi2Component c), (c))                                                     \
    X(fmi2Reset, (fmi2Component c), (c))                                                         \
    X(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),     \
      (c, vr, n, v))                                                                             \
    X(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                 \
                       fmi2Integer v[]), (c, vr, n, v))                                          \
    X(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                 \
                       fmi2Boolean v[]), (c, vr, n, v))                                          \
    X(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), \
      (c, vr, n, v))                                                                             \
    X(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                    \
                    const fmi2Real v[]), (c, vr, n, v))                                          \
    X(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                 \
                       const fmi2Integer v[]), (c, vr, n, v))                                    \
    X(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                 \
                       const fmi2Boolean v[]), (c, vr, n, v))                                    \
    X(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                  \
                      const fmi2String v[]), (c, vr, n, v))                                      \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *state), (c, state))                      \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate state), (c, state))                        \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *state), (c, state))                     \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate state, size_t *size),           \
      (c, state, size))                                                                          \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],             \
                              size_t size), (c, state, bytes, size))                             \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte bytes[], size_t size,            \
                                fmi2FMUstate *state), (c, bytes, size, state))                   \
    X(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference unknown[],        \
                                     size_t n_unknown, const fmi2ValueReference known[],         \
                                     size_t n_known, const fmi2Real dv_known[],                  \
                                     fmi2Real dv_unknown[]),                                     \
      (c, unknown, n_unknown, known, n_known, dv_known, dv_unknown))                             \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,    \
                                    const fmi2Integer order[], const fmi2Real v[]),              \
      (c, vr, n, order, v))                                                                      \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,   \
                                     const fmi2Integer order[], fmi2Real v[]),                   \
      (c, vr, n, order, v))                                                                      \
    X(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state),         \
      (c, t, h, no_prior_state))                                                                 \
    X(fmi2CancelStep, (fmi2Component c), (c))                                                    \
    X(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v), (c, s, v))        \
    X(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *v), (c, s, v))      \
    X(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v),           \
      (c, s, v))                                                                                 \
    X(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v),           \
      (c, s, v))                                                                                 \
    X(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v), (c, s, v))

/* the bridge's functions, found once it is loaded */
#define POINTER(name, params, args) static fmi2Status(*inner_##name) params = NULL;
FMI2_FORWARDED(POINTER)
#undef POINTER
static fmi2Component (*inner_fmi2Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                              const fmi2CallbackFunctions *, fmi2Boolean,
                                              fmi2Boolean) = NULL;
static void (*inner_fmi2FreeInstance)(fmi2Component) = NULL;

/* A call into an instance this loader did not make (or after the bridge was unloaded). */
#define FORWARD(name, params, args)                                                              \
    EXPORT fmi2Status name params                                                                \
    {                                                                                            \
        return inner_##name ? inner_##name args : fmi2Error;                                     \
    }
FMI2_FORWARDED(FORWARD)
#undef FORWARD

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }

EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

static int resolve(void *inner, char *error, size_t size)
{
    *(void **)&inner_fmi2Instantiate = loader_symbol(inner, "fmi2Instantiate");
    *(void **)&inner_fmi2FreeInstance = loader_symbol(inner, "fmi2FreeInstance");
    if (!inner_fmi2Instantiate || !inner_fmi2FreeInstance) {
        snprintf(error, size, "the FMU's Python bridge has no fmi2Instantiate");
        return 0;
    }
#define RESOLVE(name, params, args) *(void **)&inner_##name = loader_symbol(inner, #name);
    FMI2_FORWARDED(RESOLVE)
#undef RESOLVE
    return 1;
}

/* The host's logger takes a format string: a message with '%' in it goes through "%s". */
static void log_error(const fmi2CallbackFunctions *functions, fmi2String instance,
                      const char *message)
{
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instance, fmi2Error, "logStatusError",
                          strchr(message, '%') ? "%s" : message, message);
    else
        fprintf(stderr, "%s: %s\n", instance ? instance : "FMU", message);
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instance_name, fmi2Type fmu_type,
                                     fmi2String guid, fmi2String resource_location,
                                     const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                     fmi2Boolean logging_on)
{
    char error[2048] = "";
    void *inner = loader_inner_library(resource_location, error, sizeof error);
    if (!inner || !resolve(inner, error, sizeof error)) {
        log_error(functions, instance_name, error);
        return NULL;
    }
    return inner_fmi2Instantiate(instance_name, fmu_type, guid, resource_location, functions,
                                 visible, logging_on);
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (inner_fmi2FreeInstance)
        inner_fmi2FreeInstance(c);
}
