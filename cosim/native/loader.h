/* The part of an albedo-cosim FMU binary that finds a Python for it (see loader.c).
 *
 * An FMU that albedo-cosim builds carries two libraries in its binaries folder: this loader, under
 * the name the FMI standard gives the binary (<modelIdentifier>.so), and the binary of the FMU
 * builder (pythonfmu or pythonfmu3) beside it, which runs the model's Python code but needs a
 * Python interpreter already in the process. The loader makes sure there is one, loads the
 * builder's binary and forwards every FMI call to it. */
#ifndef ALBEDO_COSIM_LOADER_H
#define ALBEDO_COSIM_LOADER_H

#include <stddef.h>

/* File name of the FMU builder's binary, in the folder of the loader. */
#define LOADER_INNER_NAME "libpythonfmu-export.so"

/* The recorded Python environment, in the FMU's resources folder. */
#define LOADER_RECORD_NAME "albedo_cosim_python.txt"

/* The script that prints a Python's environment in the record's format, in resources too. */
#define LOADER_SCRIPT_NAME "albedo_cosim_python_env.py"

/* The environment variable naming a Python executable that overrides the record. */
#define LOADER_OVERRIDE_ENV "ALBEDO_COSIM_PYTHON"

/* Make sure the process has an initialised Python, then load the builder's binary.
 *
 * resource_uri: the fmuResourceLocation the host passed to the Instantiate call (a file URI), or
 * NULL to use the resources folder next to the loader's binaries folder.
 * Returns the dlopen handle of the builder's binary, or NULL with a message in error (at most
 * error_size bytes, NUL-terminated). Thread-safe; the work is done once per loaded loader. */
void *loader_inner_library(const char *resource_uri, char *error, size_t error_size);

/* The address of symbol in the builder's binary (NULL if it has none). */
void *loader_symbol(void *inner, const char *name);

#endif
