"""The loader that starts every FMU binary albedo-cosim builds (``loader.c``, ``fmi2_loader.c``).

The loader is compiled when the package is installed and copied into each FMU by the build as
``binaries/<platform>/<modelIdentifier>.so``, with the FMU builder's own binary beside it; it finds
a Python for the FMU in a host that has none (``docs/other-tools.md``).
"""

from pathlib import Path

HERE = Path(__file__).resolve().parent

#: the script that prints a Python's environment for the loader (copied into every FMU)
ENVIRONMENT_SCRIPT = HERE / "python_environment.py"


class LoaderMissing(RuntimeError):
    """The compiled loader is not installed (the package was not built with its C part)."""


def loader_binary(fmi_version=2):
    """Path of the compiled loader for FMI ``fmi_version`` FMUs."""
    import importlib.machinery

    stem = f"_fmi{fmi_version}_loader"
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = HERE / (stem + suffix)
        if path.is_file():
            return path
    raise LoaderMissing(f"the FMU loader {stem} is not compiled in {HERE}: reinstall albedo-cosim "
                        "with a C compiler at hand (pip install .), so that its FMUs run in hosts "
                        "without Python")
