/* Finding a Python for an albedo-cosim FMU, whatever its host (see loader.h).
 *
 * The FMU builder's binary (pythonfmu's or pythonfmu3's "export" library) runs the model's Python
 * classes through the CPython C API, but it is not linked against libpython: it expects the host
 * process to have a Python already, which holds for FMPy or libcosimpy and fails in a plain C/C++
 * host (Simulink, Dymola, OMSimulator, the FMI Compliance Checker: "undefined symbol:
 * _Py_NoneStruct"). This part, at the first Instantiate call:
 *
 *   1. looks for a Python in the process (the symbol Py_IsInitialized, initialised): a Python host
 *      is used as it is, exactly as without the loader;
 *   2. otherwise reads the Python environment recorded in the FMU's resources at build time (or,
 *      if ALBEDO_COSIM_PYTHON names a Python executable, asks that Python for its environment),
 *      opens its libpython with global symbol visibility, initialises it with that environment's
 *      home and module search path, without signal handlers, and releases the GIL;
 *   3. opens the builder's binary, which then finds the C API in the process.
 *
 * Python is never finalised: a host may unload and reload FMUs, and CPython cannot be initialised
 * twice in one process reliably (extension modules such as numpy do not support it).
 *
 * At exit: the builder's binary keeps the object that owns its interpreter state in a static
 * shared_ptr and resets it again in a library destructor, after the C++ runtime destroyed it at
 * exit; the second release corrupts the heap ("corrupted double-linked list", exit status 134,
 * PythonFMU issues #228 and #229). The loader calls the binary's own finaliser from an atexit
 * handler registered after the binary was loaded, so it runs before the C++ runtime's: the
 * shared_ptr is then empty and both later releases do nothing.
 *
 * Only the C library and the dynamic loader are used here; the CPython functions are looked up by
 * name, so the loader is not tied to one Python version. */
#define _GNU_SOURCE
#include "loader.h"

#include <dlfcn.h>
#include <errno.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <wchar.h>

extern char **environ;

#define MAX_PATHS 64
#define TEXT_SIZE 65536

/* A Python environment: what the record file (or the override's script) says. */
struct environment {
    char text[TEXT_SIZE];          /* the lines, NUL-separated once parsed */
    const char *version;           /* "3.11.7" */
    const char *executable;        /* the interpreter the FMU was built with */
    const char *library;           /* libpython's path; empty for a Python without one */
    const char *home;              /* sys.base_prefix: where the standard library lives */
    const char *stdlib;            /* the standard library's folder */
    const char *paths[MAX_PATHS];  /* sys.path, in order */
    int n_paths;
};

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static void *inner_handle = NULL;
static int exit_hook_registered = 0;
static char failure[2048] = "";     /* why the last attempt failed, kept for later calls */

static void say(char *error, size_t size, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(error, size, format, args);
    va_end(args);
}

static int is_file(const char *path)
{
    struct stat st;
    return path && *path && stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

/* The folder of this loader's binary (binaries/<platform>), into out. */
static int own_folder(char *out, size_t size)
{
    Dl_info info;
    if (!dladdr((void *)&own_folder, &info) || !info.dli_fname)
        return 0;
    snprintf(out, size, "%s", info.dli_fname);
    char *slash = strrchr(out, '/');
    if (!slash)
        return 0;
    *slash = '\0';
    return 1;
}

/* The resources folder: from a file URI (FMI 2: file:///a/b, file:/a/b, file://localhost/a/b,
 * with %xx escapes) or a path (FMI 3: /a/b/), or, without either, <binaries>/../../resources. */
static int resource_folder(const char *location, char *out, size_t size)
{
    size_t n = 0;
    if (location && strncmp(location, "file:", 5) == 0) {
        const char *p = location + 5;
        if (strncmp(p, "//localhost/", 12) == 0)
            p += 11;
        else if (strncmp(p, "///", 3) == 0)
            p += 2;
        else if (strncmp(p, "//", 2) == 0)
            return 0;          /* another host's file */
        for (; *p && n + 1 < size; p++) {
            if (p[0] == '%' && p[1] && p[2]) {
                char hex[3] = {p[1], p[2], 0};
                out[n++] = (char)strtol(hex, NULL, 16);
                p += 2;
            } else {
                out[n++] = *p;
            }
        }
        out[n] = '\0';
    } else if (location && location[0] == '/') {
        n = (size_t)snprintf(out, size, "%s", location);
        if (n >= size)
            return 0;
    } else {
        char binaries[4000];
        if (!own_folder(binaries, sizeof binaries))
            return 0;
        snprintf(out, size, "%s/../../resources", binaries);
        return 1;
    }
    while (n > 1 && out[n - 1] == '/')
        out[--n] = '\0';
    return n > 0;
}

/* Split env->text into lines and pick the keys; returns 0 with a message on a malformed text. */
static int parse_environment(struct environment *env, const char *source, char *error,
                             size_t size)
{
    env->version = env->executable = env->library = env->home = env->stdlib = NULL;
    env->n_paths = 0;
    char *line = env->text;
    while (line && *line) {
        char *next = strchr(line, '\n');
        if (next)
            *next++ = '\0';
        char *value = strchr(line, '=');
        if (line[0] != '#' && value) {
            *value++ = '\0';
            if (strcmp(line, "version") == 0) env->version = value;
            else if (strcmp(line, "executable") == 0) env->executable = value;
            else if (strcmp(line, "library") == 0) env->library = value;
            else if (strcmp(line, "home") == 0) env->home = value;
            else if (strcmp(line, "stdlib") == 0) env->stdlib = value;
            else if (strcmp(line, "path") == 0 && env->n_paths < MAX_PATHS)
                env->paths[env->n_paths++] = value;
        }
        line = next;
    }
    if (!env->version || !env->library || !env->home || !env->stdlib || env->n_paths == 0) {
        say(error, size, "%s does not describe a Python environment (it needs version, library, "
            "home, stdlib and path lines); rebuild the FMU with albedo-cosim build", source);
        return 0;
    }
    return 1;
}

static int read_record(const char *resources, struct environment *env, char *error, size_t size)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", resources, LOADER_RECORD_NAME);
    FILE *f = fopen(path, "r");
    if (!f) {
        say(error, size, "cannot read %s (%s): this FMU records the Python it needs there; "
            "rebuild it with albedo-cosim build, or set %s to a Python executable",
            path, strerror(errno), LOADER_OVERRIDE_ENV);
        return 0;
    }
    size_t n = fread(env->text, 1, sizeof env->text - 1, f);
    fclose(f);
    env->text[n] = '\0';
    return parse_environment(env, path, error, size);
}

/* Ask the Python executable `python` for its environment (the script in the resources). */
static int ask_python(const char *python, const char *resources, struct environment *env,
                      char *error, size_t size)
{
    char script[4096];
    snprintf(script, sizeof script, "%s/%s", resources, LOADER_SCRIPT_NAME);
    int pipe_fds[2];
    if (pipe(pipe_fds) != 0) {
        say(error, size, "%s=%s: cannot make a pipe (%s)", LOADER_OVERRIDE_ENV, python,
            strerror(errno));
        return 0;
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&actions, pipe_fds[0]);
    char *argv[] = {(char *)python, "-I", script, NULL};
    pid_t pid;
    int spawned = posix_spawn(&pid, python, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(pipe_fds[1]);
    if (spawned != 0) {
        close(pipe_fds[0]);
        say(error, size, "%s=%s: cannot run it (%s); set it to a Python executable",
            LOADER_OVERRIDE_ENV, python, strerror(spawned));
        return 0;
    }
    size_t n = 0;
    ssize_t got;
    while (n < sizeof env->text - 1 &&
           (got = read(pipe_fds[0], env->text + n, sizeof env->text - 1 - n)) > 0)
        n += (size_t)got;
    env->text[n] = '\0';
    close(pipe_fds[0]);
    int status = 0;
    waitpid(pid, &status, 0);
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
        say(error, size, "%s=%s: running it on %s failed (exit status %d); set it to a Python "
            "executable of an environment with the project's dependencies",
            LOADER_OVERRIDE_ENV, python, script, WIFEXITED(status) ? WEXITSTATUS(status) : -1);
        return 0;
    }
    char source[4200];
    snprintf(source, sizeof source, "the output of %s %s", python, script);
    return parse_environment(env, source, error, size);
}

/* Append the Python string literal of s (single-quoted, escaped) to out. */
static int append_literal(char *out, size_t size, size_t *n, const char *s)
{
    if (*n + 2 >= size) return 0;
    out[(*n)++] = '\'';
    for (; *s; s++) {
        if (*n + 5 >= size) return 0;
        unsigned char c = (unsigned char)*s;
        if (c == '\\' || c == '\'') {
            out[(*n)++] = '\\';
            out[(*n)++] = (char)c;
        } else if (c < 0x20) {
            *n += (size_t)snprintf(out + *n, size - *n, "\\x%02x", c);
        } else {
            out[(*n)++] = (char)c;
        }
    }
    out[(*n)++] = '\'';
    out[*n] = '\0';
    return 1;
}

/* The CPython functions the start needs, by name. */
struct cpython {
    int (*is_initialized)(void);
    void (*initialize_ex)(int);
    wchar_t *(*decode_locale)(const char *, size_t *);
    void (*set_python_home)(const wchar_t *);
    void (*set_program_name)(const wchar_t *);
    int (*run_simple_string)(const char *);
    void *(*save_thread)(void);
    const char *(*get_version)(void);
};

static int look_up(void *where, struct cpython *py)
{
    *(void **)&py->is_initialized = dlsym(where, "Py_IsInitialized");
    *(void **)&py->initialize_ex = dlsym(where, "Py_InitializeEx");
    *(void **)&py->decode_locale = dlsym(where, "Py_DecodeLocale");
    *(void **)&py->set_python_home = dlsym(where, "Py_SetPythonHome");
    *(void **)&py->set_program_name = dlsym(where, "Py_SetProgramName");
    *(void **)&py->run_simple_string = dlsym(where, "PyRun_SimpleString");
    *(void **)&py->save_thread = dlsym(where, "PyEval_SaveThread");
    *(void **)&py->get_version = dlsym(where, "Py_GetVersion");
    return py->is_initialized && py->initialize_ex && py->decode_locale &&
           py->run_simple_string && py->save_thread && py->get_version;
}

static void set_flag(void *where, const char *name)
{
    int *flag = (int *)dlsym(where, name);
    if (flag)
        *flag = 1;
}

/* Start the Python of env in this process, which has none initialised. */
static int start_python(const struct environment *env, char *error, size_t size)
{
    struct cpython py;
    void *where = RTLD_DEFAULT;
    if (!look_up(RTLD_DEFAULT, &py)) {        /* no libpython in the process yet: open env's */
        if (!env->library[0]) {
            say(error, size, "the Python %s (%s) has no shared libpython (it was built without "
                "--enable-shared), so a host without Python cannot start it; use a Python "
                "built with a shared library, or run the FMU in a Python host", env->version,
                env->executable ? env->executable : "?");
            return 0;
        }
        if (!is_file(env->library)) {
            say(error, size, "libpython %s (Python %s) is not there: this FMU runs with the "
                "Python environment it was built in, on the machine it was built on; rebuild "
                "it there with albedo-cosim build, or set %s to a Python executable of an "
                "environment with the project's dependencies", env->library, env->version,
                LOADER_OVERRIDE_ENV);
            return 0;
        }
        where = dlopen(env->library, RTLD_NOW | RTLD_GLOBAL);
        if (!where) {
            say(error, size, "cannot load %s: %s", env->library, dlerror());
            return 0;
        }
        if (!look_up(where, &py)) {
            say(error, size, "%s lacks the CPython functions an FMU needs", env->library);
            return 0;
        }
    }
    size_t major_minor = strcspn(env->version, ".");
    major_minor += strcspn(env->version + major_minor + 1, ".") + 1;
    if (strncmp(py.get_version(), env->version, major_minor) != 0 ||
        (py.get_version()[major_minor] != '.' && py.get_version()[major_minor] != ' ')) {
        say(error, size, "the process has Python %.*s loaded but not running, and the FMU's "
            "environment is Python %s", 8, py.get_version(), env->version);
        return 0;
    }
    char encodings[4200];
    snprintf(encodings, sizeof encodings, "%s/encodings/__init__.py", env->stdlib);
    if (!is_file(encodings)) {
        say(error, size, "the standard library of Python %s is not at %s: the FMU's recorded "
            "environment is gone; rebuild the FMU or set %s", env->version, env->stdlib,
            LOADER_OVERRIDE_ENV);
        return 0;
    }
    /* the environment is the recorded one, not the host's PYTHON* variables or user site */
    set_flag(where, "Py_IgnoreEnvironmentFlag");
    set_flag(where, "Py_NoUserSiteDirectory");
    set_flag(where, "Py_NoSiteFlag");
    /* these stay valid for the life of the process, as CPython requires */
    wchar_t *home = py.decode_locale(env->home, NULL);
    if (py.set_python_home && home)
        py.set_python_home(home);
    if (py.set_program_name && env->executable && env->executable[0]) {
        wchar_t *program = py.decode_locale(env->executable, NULL);
        if (program)
            py.set_program_name(program);
    }
    py.initialize_ex(0);                  /* 0: leave the host's signal handlers alone */
    if (!py.is_initialized()) {
        say(error, size, "Python %s (%s) did not start", env->version, env->library);
        return 0;
    }
    static char code[TEXT_SIZE + 4096];
    size_t n = (size_t)snprintf(code, sizeof code, "import sys\nsys.path[:] = [");
    for (int i = 0; i < env->n_paths; i++) {
        if (!append_literal(code, sizeof code, &n, env->paths[i]) || n + 3 >= sizeof code) {
            say(error, size, "the module search path of Python %s is too long", env->version);
            return 0;
        }
        code[n++] = ',';
        code[n] = '\0';
    }
    snprintf(code + n, sizeof code - n, "]\n");
    if (py.run_simple_string(code) != 0) {
        say(error, size, "Python %s started but setting its module search path failed",
            env->version);
        return 0;
    }
    py.save_thread();                     /* release the GIL: any thread may call the FMU now */
    return 1;
}

static int host_has_python(void)
{
    int (*is_initialized)(void);
    *(void **)&is_initialized = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    return is_initialized && is_initialized();
}

/* The bridge's finaliser, while its state is intact (see the top of this file). It only empties
 * the bridge's handle on its interpreter state, so calling it twice does no harm. */
static void finalize_inner(void)
{
    void (*finalize)(void);
    if (inner_handle) {
        *(void **)&finalize = dlsym(inner_handle, "finalizePythonInterpreter");
        if (finalize)
            finalize();
    }
}

/* At exit: before the C++ runtime's exit handlers (registered when the bridge was loaded, so they
 * run after this one). The bridge stays loaded: a host may still free its instances. */
static void finalize_inner_at_exit(void)
{
    pthread_mutex_lock(&lock);
    finalize_inner();
    pthread_mutex_unlock(&lock);
}

/* When the host unloads this loader (this destructor runs before the atexit handlers of the
 * library being unloaded): finalise the bridge and release it, so that a host that loads and
 * unloads many FMUs does not keep their bridges open. (At process exit the dynamic loader keeps
 * every library mapped until all destructors have run.) */
__attribute__((destructor)) static void unload_inner(void)
{
    pthread_mutex_lock(&lock);
    finalize_inner();
    if (inner_handle) {
        dlclose(inner_handle);
        inner_handle = NULL;
    }
    pthread_mutex_unlock(&lock);
}

void *loader_inner_library(const char *resource_uri, char *error, size_t error_size)
{
    pthread_mutex_lock(&lock);
    if (inner_handle || failure[0]) {
        if (!inner_handle)
            say(error, error_size, "%s", failure);
        pthread_mutex_unlock(&lock);
        return inner_handle;
    }
    char message[sizeof failure] = "";
    char resources[4096], binaries[4000], inner_path[4200];
    if (!own_folder(binaries, sizeof binaries)) {
        say(message, sizeof message, "cannot find the FMU's binaries folder");
        goto failed;
    }
    if (!host_has_python()) {
        static struct environment env;    /* large; used once */
        if (!resource_folder(resource_uri, resources, sizeof resources)) {
            say(message, sizeof message, "the resource location %s is not a local file URI",
                resource_uri ? resource_uri : "(none)");
            goto failed;
        }
        const char *python = getenv(LOADER_OVERRIDE_ENV);
        int ok = (python && python[0])
                     ? ask_python(python, resources, &env, message, sizeof message)
                     : read_record(resources, &env, message, sizeof message);
        if (!ok || !start_python(&env, message, sizeof message))
            goto failed;
    }
    snprintf(inner_path, sizeof inner_path, "%s/%s", binaries, LOADER_INNER_NAME);
    inner_handle = dlopen(inner_path, RTLD_NOW | RTLD_LOCAL);
    if (!inner_handle) {
        say(message, sizeof message, "cannot load the FMU's Python bridge %s: %s", inner_path,
            dlerror());
        goto failed;
    }
    if (!exit_hook_registered && atexit(finalize_inner_at_exit) == 0)
        exit_hook_registered = 1;
    pthread_mutex_unlock(&lock);
    return inner_handle;

failed:
    snprintf(failure, sizeof failure, "%s", message);
    say(error, error_size, "%s", message);
    pthread_mutex_unlock(&lock);
    return NULL;
}

void *loader_symbol(void *inner, const char *name)
{
    return inner ? dlsym(inner, name) : NULL;
}
