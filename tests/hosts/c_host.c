/* A minimal FMI co-simulation host without Python, for the tests (tests/test_hostless.py).
 *
 *   c_host 2 UNZIPPED_FMU MODEL_IDENTIFIER GUID STEPS STEP_SIZE VR...
 *   c_host 3 UNZIPPED_FMU MODEL_IDENTIFIER TOKEN STEPS STEP_SIZE VR[:N]...
 *
 * loads binaries/<platform>/<MODEL_IDENTIFIER>.so of the extracted FMU, instantiates it,
 * initialises it at t = 0, makes STEPS steps of STEP_SIZE seconds (t = k h from the step index)
 * and prints the Real/Float64 value of each value reference VR, one per line (%.17g); for FMI 3,
 * VR:N reads an array variable of N elements (N lines). It frees
 * the instance and unloads the binary before it exits. Exit status 0 on success, 1 on any
 * failure (the FMU's log messages go to stderr). */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *(*instantiate2_t)(const char *, int, const char *, const char *, const void *, int,
                                int);
typedef int (*status_t)(void *, ...);

struct callbacks2 {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocate)(size_t, size_t);
    void (*free_memory)(void *);
    void *step_finished;
    void *environment;
};

static void log_fmi2(void *env, const char *instance, int status, const char *category,
                 const char *message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %d %s] ", instance ? instance : "?", status, category ? category : "");
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static void log_fmi3(void *env, int status, const char *category, const char *message)
{
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", status, category ? category : "", message);
}

static void *need(void *library, const char *name)
{
    void *f = dlsym(library, name);
    if (!f) {
        fprintf(stderr, "the FMU binary has no %s\n", name);
        exit(1);
    }
    return f;
}

#define CHECK(call)                                                                              \
    do {                                                                                         \
        int status_ = (call);                                                                    \
        if (status_ != 0) {                                                                      \
            fprintf(stderr, "%s returned %d\n", #call, status_);                                 \
            return 1;                                                                            \
        }                                                                                        \
    } while (0)

static int run2(void *library, const char *folder, const char *guid, long steps, double h,
                int n, unsigned int *vrs, double *values)
{
    instantiate2_t instantiate = (instantiate2_t)need(library, "fmi2Instantiate");
    int (*setup)(void *, int, double, double, int, double) = need(library, "fmi2SetupExperiment");
    int (*enter)(void *) = need(library, "fmi2EnterInitializationMode");
    int (*exit_init)(void *) = need(library, "fmi2ExitInitializationMode");
    int (*do_step)(void *, double, double, int) = need(library, "fmi2DoStep");
    int (*get_real)(void *, const unsigned int *, size_t, double *) = need(library, "fmi2GetReal");
    int (*terminate)(void *) = need(library, "fmi2Terminate");
    void (*free_instance)(void *) = need(library, "fmi2FreeInstance");
    struct callbacks2 callbacks = {log_fmi2, calloc, free, NULL, NULL};
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", folder);
    void *c = instantiate("host", 1, guid, uri, &callbacks, 0, 1);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 1;
    }
    CHECK(setup(c, 0, 0.0, 0.0, 1, steps * h));
    CHECK(enter(c));
    CHECK(exit_init(c));
    for (long k = 0; k < steps; k++)
        CHECK(do_step(c, k * h, h, 1));
    CHECK(get_real(c, vrs, (size_t)n, values));
    CHECK(terminate(c));
    free_instance(c);
    return 0;
}

static int run3(void *library, const char *folder, const char *token, long steps, double h,
                int n, unsigned int *vrs, size_t *counts, double *values)
{
    void *(*instantiate)(const char *, const char *, const char *, bool, bool, bool, bool,
                         const unsigned int *, size_t, void *, void *, void *) =
        need(library, "fmi3InstantiateCoSimulation");
    int (*enter)(void *, bool, double, double, bool, double) =
        need(library, "fmi3EnterInitializationMode");
    int (*exit_init)(void *) = need(library, "fmi3ExitInitializationMode");
    int (*do_step)(void *, double, double, bool, bool *, bool *, bool *, double *) =
        need(library, "fmi3DoStep");
    int (*get_float64)(void *, const unsigned int *, size_t, double *, size_t) =
        need(library, "fmi3GetFloat64");
    int (*terminate)(void *) = need(library, "fmi3Terminate");
    void (*free_instance)(void *) = need(library, "fmi3FreeInstance");
    char path[4200];
    snprintf(path, sizeof path, "%s/resources/", folder);
    void *c = instantiate("host", token, path, false, true, false, false, NULL, 0, NULL,
                          (void *)log_fmi3, NULL);
    if (!c) {
        fprintf(stderr, "fmi3InstantiateCoSimulation failed\n");
        return 1;
    }
    CHECK(enter(c, false, 0.0, 0.0, true, steps * h));
    CHECK(exit_init(c));
    bool event, terminate_now, early;
    double last;
    for (long k = 0; k < steps; k++)
        CHECK(do_step(c, k * h, h, true, &event, &terminate_now, &early, &last));
    for (int i = 0, at = 0; i < n; at += (int)counts[i], i++)
        CHECK(get_float64(c, &vrs[i], 1, &values[at], counts[i]));
    CHECK(terminate(c));
    free_instance(c);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s 2|3 UNZIPPED_FMU MODEL_IDENTIFIER GUID STEPS STEP_SIZE VR...\n",
                argv[0]);
        return 2;
    }
    int version = atoi(argv[1]);
    const char *folder = argv[2];
    char binary[4200];
    snprintf(binary, sizeof binary, "%s/binaries/%s/%s.so", folder,
             version == 3 ? "x86_64-linux" : "linux64", argv[3]);
    long steps = atol(argv[5]);
    double h = atof(argv[6]);
    int n = argc - 7, n_values = 0;
    unsigned int *vrs = calloc((size_t)n, sizeof *vrs);
    size_t *counts = calloc((size_t)n, sizeof *counts);
    for (int i = 0; i < n; i++) {
        char *rest;
        vrs[i] = (unsigned int)strtoul(argv[7 + i], &rest, 10);
        counts[i] = (version == 3 && *rest == ':') ? strtoul(rest + 1, NULL, 10) : 1;
        n_values += (int)counts[i];
    }
    double *values = calloc((size_t)n_values, sizeof *values);
    void *library = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "cannot load %s: %s\n", binary, dlerror());
        return 1;
    }
    int failed = version == 3 ? run3(library, folder, argv[4], steps, h, n, vrs, counts, values)
                              : run2(library, folder, argv[4], steps, h, n, vrs, values);
    if (!failed)
        for (int i = 0; i < n_values; i++)
            printf("%.17g\n", values[i]);
    dlclose(library);
    free(vrs);
    free(counts);
    free(values);
    return failed;
}
