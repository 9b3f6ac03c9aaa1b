/* The FMI 3.0 binary of an albedo-cosim FMU: finds a Python (loader.c), then forwards every
 * FMI 3.0 function to pythonfmu3's binary beside it.
 *
 * The types below are those of the FMI 3.0 standard (fmi3PlatformTypes.h, fmi3FunctionTypes.h). */
#include "loader.h"

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef float fmi3Float32;
typedef double fmi3Float64;
typedef int8_t fmi3Int8;
typedef uint8_t fmi3UInt8;
typedef int16_t fmi3Int16;
typedef uint16_t fmi3UInt16;
typedef int32_t fmi3Int32;
typedef uint32_t fmi3UInt32;
typedef int64_t fmi3Int64;
typedef uint64_t fmi3UInt64;
typedef bool fmi3Boolean;
typedef char fmi3Char;
typedef const fmi3Char *fmi3String;
typedef uint8_t fmi3Byte;
typedef const fmi3Byte *fmi3Binary;
typedef bool fmi3Clock;

typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef enum {
    fmi3Independent, fmi3Constant, fmi3Fixed, fmi3Tunable, fmi3Discrete, fmi3Dependent
} fmi3DependencyKind;
typedef enum {
    fmi3IntervalNotYetKnown, fmi3IntervalUnchanged, fmi3IntervalChanged
} fmi3IntervalQualifier;

typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String,
                                       fmi3String);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean *, fmi3Float64 *);
typedef void (*fmi3ClockUpdateCallback)(fmi3InstanceEnvironment);
typedef void (*fmi3LockPreemptionCallback)(void);
typedef void (*fmi3UnlockPreemptionCallback)(void);

#define EXPORT __attribute__((visibility("default")))
#define VR const fmi3ValueReference vr[], size_t n_vr

/* getters and setters of one value type: Get<T>, Set<T> */
#define FMI3_TYPED(X, T)                                                                         \
    X(fmi3Get##T, (fmi3Instance c, VR, fmi3##T v[], size_t n), (c, vr, n_vr, v, n))              \
    X(fmi3Set##T, (fmi3Instance c, VR, const fmi3##T v[], size_t n), (c, vr, n_vr, v, n))

/* Every function that takes an instance and returns an fmi3Status: name, parameters, arguments. */
#define FMI3_FORWARDED(X)                                                                        \
    X(fmi3SetDebugLogging, (fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]),   \
      (c, on, n, cat))                                                                           \
    X(fmi3EnterInitializationMode, (fmi3Instance c, fmi3Boolean tolerance_defined,               \
                                    fmi3Float64 tolerance, fmi3Float64 start,                    \
                                    fmi3Boolean stop_defined, fmi3Float64 stop),                 \
      (c, tolerance_defined, tolerance, start, stop_defined, stop))                              \
    X(fmi3ExitInitializationMode, (fmi3Instance c), (c))                                         \
    X(fmi3EnterEventMode, (fmi3Instance c), (c))                                                 \
    X(fmi3Terminate, (fmi3Instance c), (c))                                                      \
    X(fmi3Reset, (fmi3Instance c), (c))                                                          \
    FMI3_TYPED(X, Float32) FMI3_TYPED(X, Float64) FMI3_TYPED(X, Int8) FMI3_TYPED(X, UInt8)       \
    FMI3_TYPED(X, Int16) FMI3_TYPED(X, UInt16) FMI3_TYPED(X, Int32) FMI3_TYPED(X, UInt32)        \
    FMI3_TYPED(X, Int64) FMI3_TYPED(X, UInt64) FMI3_TYPED(X, Boolean) FMI3_TYPED(X, String)      \
    X(fmi3GetBinary, (fmi3Instance c, VR, size_t sizes[], fmi3Binary v[], size_t n),             \
      (c, vr, n_vr, sizes, v, n))                                                                \
    X(fmi3SetBinary, (fmi3Instance c, VR, const size_t sizes[], const fmi3Binary v[], size_t n), \
      (c, vr, n_vr, sizes, v, n))                                                                \
    X(fmi3GetClock, (fmi3Instance c, VR, fmi3Clock v[]), (c, vr, n_vr, v))                       \
    X(fmi3SetClock, (fmi3Instance c, VR, const fmi3Clock v[]), (c, vr, n_vr, v))                 \
    X(fmi3GetNumberOfVariableDependencies, (fmi3Instance c, fmi3ValueReference vr, size_t *n),   \
      (c, vr, n))                                                                                \
    X(fmi3GetVariableDependencies, (fmi3Instance c, fmi3ValueReference dependent,                \
                                    size_t dependent_elements[],                                 \
                                    fmi3ValueReference independents[],                           \
                                    size_t independent_elements[],                               \
                                    fmi3DependencyKind kinds[], size_t n),                       \
      (c, dependent, dependent_elements, independents, independent_elements, kinds, n))          \
    X(fmi3GetFMUState, (fmi3Instance c, fmi3FMUState *state), (c, state))                       \
    X(fmi3SetFMUState, (fmi3Instance c, fmi3FMUState state), (c, state))                         \
    X(fmi3FreeFMUState, (fmi3Instance c, fmi3FMUState *state), (c, state))                      \
    X(fmi3SerializedFMUStateSize, (fmi3Instance c, fmi3FMUState state, size_t *size),            \
      (c, state, size))                                                                          \
    X(fmi3SerializeFMUState, (fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[],              \
                              size_t size), (c, state, bytes, size))                             \
    X(fmi3DeserializeFMUState, (fmi3Instance c, const fmi3Byte bytes[], size_t size,             \
                                fmi3FMUState *state), (c, bytes, size, state))                   \
    X(fmi3GetDirectionalDerivative, (fmi3Instance c, const fmi3ValueReference unknowns[],        \
                                     size_t n_unknowns, const fmi3ValueReference knowns[],       \
                                     size_t n_knowns, const fmi3Float64 seed[], size_t n_seed,   \
                                     fmi3Float64 sensitivity[], size_t n_sensitivity),           \
      (c, unknowns, n_unknowns, knowns, n_knowns, seed, n_seed, sensitivity, n_sensitivity))     \
    X(fmi3GetAdjointDerivative, (fmi3Instance c, const fmi3ValueReference unknowns[],            \
                                 size_t n_unknowns, const fmi3ValueReference knowns[],           \
                                 size_t n_knowns, const fmi3Float64 seed[], size_t n_seed,       \
                                 fmi3Float64 sensitivity[], size_t n_sensitivity),               \
      (c, unknowns, n_unknowns, knowns, n_knowns, seed, n_seed, sensitivity, n_sensitivity))     \
    X(fmi3EnterConfigurationMode, (fmi3Instance c), (c))                                         \
    X(fmi3ExitConfigurationMode, (fmi3Instance c), (c))                                          \
    X(fmi3GetIntervalDecimal, (fmi3Instance c, VR, fmi3Float64 intervals[],                      \
                               fmi3IntervalQualifier qualifiers[]),                              \
      (c, vr, n_vr, intervals, qualifiers))                                                      \
    X(fmi3GetIntervalFraction, (fmi3Instance c, VR, fmi3UInt64 counters[],                       \
                                fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]),   \
      (c, vr, n_vr, counters, resolutions, qualifiers))                                          \
    X(fmi3GetShiftDecimal, (fmi3Instance c, VR, fmi3Float64 shifts[]), (c, vr, n_vr, shifts))    \
    X(fmi3GetShiftFraction, (fmi3Instance c, VR, fmi3UInt64 counters[],                          \
                             fmi3UInt64 resolutions[]), (c, vr, n_vr, counters, resolutions))    \
    X(fmi3SetIntervalDecimal, (fmi3Instance c, VR, const fmi3Float64 intervals[]),               \
      (c, vr, n_vr, intervals))                                                                  \
    X(fmi3SetIntervalFraction, (fmi3Instance c, VR, const fmi3UInt64 counters[],                 \
                                const fmi3UInt64 resolutions[]),                                 \
      (c, vr, n_vr, counters, resolutions))                                                      \
    X(fmi3SetShiftDecimal, (fmi3Instance c, VR, const fmi3Float64 shifts[]),                     \
      (c, vr, n_vr, shifts))                                                                     \
    X(fmi3SetShiftFraction, (fmi3Instance c, VR, const fmi3UInt64 counters[],                    \
                             const fmi3UInt64 resolutions[]),                                    \
      (c, vr, n_vr, counters, resolutions))                                                      \
    X(fmi3EvaluateDiscreteStates, (fmi3Instance c), (c))                                         \
    X(fmi3UpdateDiscreteStates, (fmi3Instance c, fmi3Boolean *update_needed,                     \
                                 fmi3Boolean *terminate, fmi3Boolean *nominals_changed,          \
                                 fmi3Boolean *values_changed, fmi3Boolean *next_defined,         \
                                 fmi3Float64 *next_time),                                        \
      (c, update_needed, terminate, nominals_changed, values_changed, next_defined, next_time))  \
    X(fmi3EnterContinuousTimeMode, (fmi3Instance c), (c))                                        \
    X(fmi3CompletedIntegratorStep, (fmi3Instance c, fmi3Boolean no_prior_state,                  \
                                    fmi3Boolean *enter_event_mode, fmi3Boolean *terminate),      \
      (c, no_prior_state, enter_event_mode, terminate))                                          \
    X(fmi3SetTime, (fmi3Instance c, fmi3Float64 t), (c, t))                                      \
    X(fmi3SetContinuousStates, (fmi3Instance c, const fmi3Float64 x[], size_t n), (c, x, n))     \
    X(fmi3GetContinuousStateDerivatives, (fmi3Instance c, fmi3Float64 dx[], size_t n),           \
      (c, dx, n))                                                                                \
    X(fmi3GetEventIndicators, (fmi3Instance c, fmi3Float64 z[], size_t n), (c, z, n))            \
    X(fmi3GetContinuousStates, (fmi3Instance c, fmi3Float64 x[], size_t n), (c, x, n))           \
    X(fmi3GetNominalsOfContinuousStates, (fmi3Instance c, fmi3Float64 x[], size_t n),            \
      (c, x, n))                                                                                 \
    X(fmi3GetNumberOfEventIndicators, (fmi3Instance c, size_t *n), (c, n))                      \
    X(fmi3GetNumberOfContinuousStates, (fmi3Instance c, size_t *n), (c, n))                     \
    X(fmi3EnterStepMode, (fmi3Instance c), (c))                                                  \
    X(fmi3GetOutputDerivatives, (fmi3Instance c, VR, const fmi3Int32 orders[], fmi3Float64 v[],  \
                                 size_t n), (c, vr, n_vr, orders, v, n))                         \
    X(fmi3DoStep, (fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior_state,     \
                   fmi3Boolean *event_handling_needed, fmi3Boolean *terminate,                   \
                   fmi3Boolean *early_return, fmi3Float64 *last_successful_time),                \
      (c, t, h, no_prior_state, event_handling_needed, terminate, early_return,                  \
       last_successful_time))                                                                    \
    X(fmi3ActivateModelPartition, (fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t),     \
      (c, clock, t))

#define POINTER(name, params, args) static fmi3Status(*inner_##name) params = NULL;
FMI3_FORWARDED(POINTER)
#undef POINTER

#define FORWARD(name, params, args)                                                              \
    EXPORT fmi3Status name params                                                                \
    {                                                                                            \
        return inner_##name ? inner_##name args : fmi3Error;                                     \
    }
FMI3_FORWARDED(FORWARD)
#undef FORWARD

static fmi3Instance (*inner_fmi3InstantiateModelExchange)(fmi3String, fmi3String, fmi3String,
                                                          fmi3Boolean, fmi3Boolean,
                                                          fmi3InstanceEnvironment,
                                                          fmi3LogMessageCallback) = NULL;
static fmi3Instance (*inner_fmi3InstantiateCoSimulation)(
    fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean, fmi3Boolean, fmi3Boolean,
    const fmi3ValueReference[], size_t, fmi3InstanceEnvironment, fmi3LogMessageCallback,
    fmi3IntermediateUpdateCallback) = NULL;
static fmi3Instance (*inner_fmi3InstantiateScheduledExecution)(
    fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean, fmi3InstanceEnvironment,
    fmi3LogMessageCallback, fmi3ClockUpdateCallback, fmi3LockPreemptionCallback,
    fmi3UnlockPreemptionCallback) = NULL;
static void (*inner_fmi3FreeInstance)(fmi3Instance) = NULL;

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

/* Load the bridge (once) and find its functions; on failure, tell the host's logger why. */
static int ready(fmi3String resource_path, fmi3InstanceEnvironment environment,
                 fmi3LogMessageCallback log)
{
    char error[2048] = "";
    void *inner = loader_inner_library(resource_path, error, sizeof error);
    if (inner) {
        *(void **)&inner_fmi3InstantiateModelExchange =
            loader_symbol(inner, "fmi3InstantiateModelExchange");
        *(void **)&inner_fmi3InstantiateCoSimulation =
            loader_symbol(inner, "fmi3InstantiateCoSimulation");
        *(void **)&inner_fmi3InstantiateScheduledExecution =
            loader_symbol(inner, "fmi3InstantiateScheduledExecution");
        *(void **)&inner_fmi3FreeInstance = loader_symbol(inner, "fmi3FreeInstance");
#define RESOLVE(name, params, args) *(void **)&inner_##name = loader_symbol(inner, #name);
        FMI3_FORWARDED(RESOLVE)
#undef RESOLVE
        if (inner_fmi3FreeInstance)
            return 1;
        snprintf(error, sizeof error, "the FMU's Python bridge has no fmi3FreeInstance");
    }
    if (log)
        log(environment, fmi3Error, "logStatusError", error);
    else
        fprintf(stderr, "FMU: %s\n", error);
    return 0;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                                 fmi3String resource_path, fmi3Boolean visible,
                                                 fmi3Boolean logging_on,
                                                 fmi3InstanceEnvironment environment,
                                                 fmi3LogMessageCallback log)
{
    if (!ready(resource_path, environment, log) || !inner_fmi3InstantiateModelExchange)
        return NULL;
    return inner_fmi3InstantiateModelExchange(name, token, resource_path, visible, logging_on,
                                              environment, log);
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resource_path, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3Boolean event_mode_used, fmi3Boolean early_return_allowed,
    const fmi3ValueReference required[], size_t n_required, fmi3InstanceEnvironment environment,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback intermediate_update)
{
    if (!ready(resource_path, environment, log) || !inner_fmi3InstantiateCoSimulation)
        return NULL;
    return inner_fmi3InstantiateCoSimulation(name, token, resource_path, visible, logging_on,
                                             event_mode_used, early_return_allowed, required,
                                             n_required, environment, log, intermediate_update);
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String resource_path, fmi3Boolean visible,
    fmi3Boolean logging_on, fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
    fmi3ClockUpdateCallback clock_update, fmi3LockPreemptionCallback lock,
    fmi3UnlockPreemptionCallback unlock)
{
    if (!ready(resource_path, environment, log) || !inner_fmi3InstantiateScheduledExecution)
        return NULL;
    return inner_fmi3InstantiateScheduledExecution(name, token, resource_path, visible,
                                                   logging_on, environment, log, clock_update,
                                                   lock, unlock);
}

EXPORT void fmi3FreeInstance(fmi3Instance c)
{
    if (inner_fmi3FreeInstance)
        inner_fmi3FreeInstance(c);
}
