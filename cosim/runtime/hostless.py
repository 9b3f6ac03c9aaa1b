"""What makes an FMU built here run in a host without Python (the C loader of ``cosim/native``).

The FMU builders (pythonfmu, pythonfmu3) put a binary into the FMU that runs the slave class
through the CPython C API but expects the host process to have a Python already. The build
therefore moves that binary aside (``binaries/<platform>/libpythonfmu-export.so``) and puts the
project's loader in its place (``binaries/<platform>/<modelIdentifier>.so``), with the environment
of the Python that built the FMU recorded in ``resources/albedo_cosim_python.txt``: the loader
starts that Python when the host has none, and forwards every FMI call
(``docs/other-tools.md``).
"""

import functools
import subprocess
import sys

from ..native import ENVIRONMENT_SCRIPT, loader_binary

#: FMI version -> the binaries folder of the platform the loader is compiled for
PLATFORM_FOLDER = {2: "binaries/linux64", 3: "binaries/x86_64-linux"}

INNER_NAME = "libpythonfmu-export.so"          # loader.h: LOADER_INNER_NAME
RECORD_NAME = "albedo_cosim_python.txt"        # loader.h: LOADER_RECORD_NAME
SCRIPT_NAME = "albedo_cosim_python_env.py"     # loader.h: LOADER_SCRIPT_NAME
OVERRIDE_ENV = "ALBEDO_COSIM_PYTHON"           # loader.h: LOADER_OVERRIDE_ENV


class HostlessError(RuntimeError):
    """The FMU cannot be made to run without a Python host (the message says why)."""


@functools.lru_cache(maxsize=None)
def python_record(executable=None):
    """The record of ``executable``'s environment (default: this interpreter), as the loader reads
    it: the text that ``python -I cosim/native/python_environment.py`` prints."""
    python = executable or sys.executable
    done = subprocess.run([python, "-I", str(ENVIRONMENT_SCRIPT)], capture_output=True,
                          text=True, timeout=60)
    if done.returncode != 0:
        raise HostlessError(f"{python} -I {ENVIRONMENT_SCRIPT} failed: {done.stderr.strip()}")
    return done.stdout


def record_fields(record):
    """{key: value} of a record ('path' holds the list of module search path entries)."""
    fields = {"path": []}
    for line in record.splitlines():
        key, sep, value = line.partition("=")
        if sep and not line.startswith("#"):
            if key == "path":
                fields["path"].append(value)
            else:
                fields[key] = value
    return fields


def needs(record):
    """The sentence modelDescription's description gets: what a host needs to run the FMU."""
    fields = record_fields(record)
    where = fields.get("executable", "?")
    if not fields.get("library"):
        return (f"Runs in Python hosts (FMPy, libcosimpy) with the project's dependencies; "
                f"the Python it was built with ({where}, {fields.get('version')}) has no shared "
                f"libpython, so hosts without Python cannot start it.")
    return (f"Runs in any FMI host on the machine it was built on: when the host has no Python, "
            f"the FMU starts Python {fields.get('version')} of the environment of {where}; "
            f"{OVERRIDE_ENV}=/path/to/python names another environment with numpy, scipy and "
            f"sgp4.")


#: how the sentence of :func:`needs` starts (both forms)
NEEDS_STARTS = ("Runs in any FMI host", "Runs in Python hosts")


def split_description(description):
    """(the model's own description, the sentence of :func:`needs` or '') of an FMU's
    description."""
    text = description or ""
    for start in NEEDS_STARTS:
        at = text.find(start)
        if at >= 0:
            return text[:at].rstrip(" ."), text[at:]
    return text, ""


def install_loader(members, identifier, fmi_version, record):
    """Put the loader in place of the builder's binary in an FMU's archive ``members``
    ({name: bytes}, changed in place) and record the environment in its resources."""
    folder = PLATFORM_FOLDER[fmi_version]
    binary = f"{folder}/{identifier}.so"
    if binary not in members:
        raise HostlessError(f"{identifier}: the builder wrote no {binary}")
    members[f"{folder}/{INNER_NAME}"] = members.pop(binary)
    members[binary] = loader_binary(fmi_version).read_bytes()
    members[f"resources/{RECORD_NAME}"] = record.encode()
    members[f"resources/{SCRIPT_NAME}"] = ENVIRONMENT_SCRIPT.read_bytes()


def loader_digest(fmi_version=2):
    """Bytes that change when what :func:`install_loader` adds changes (for the FMU cache key)."""
    return (loader_binary(fmi_version).read_bytes() + ENVIRONMENT_SCRIPT.read_bytes()
            + python_record().encode())
