"""Print this Python's environment in the format the FMU binary's loader reads (loader.c).

Run as ``python -I python_environment.py``: the build records the environment of the Python it
runs in into every FMU's resources (``albedo_cosim_python.txt``), and an FMU loaded in a host
without Python starts that Python from it. With ``ALBEDO_COSIM_PYTHON=/path/to/python`` in the
host's environment, the loader runs this very script (from the FMU's resources) with that Python
instead. Only the standard library is used. Lines are ``key=value``; ``path`` repeats, in
``sys.path`` order.
"""

import os
import sys
import sysconfig


def shared_library():
    """The path of this Python's libpython, or '' for a Python built without one."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return ""
    folder = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and os.path.isfile(os.path.join(folder, name)):
            return os.path.join(folder, name)
    return ""


def lines():
    """The record's lines for the running interpreter."""
    out = ["# the Python an albedo-cosim FMU starts when its host has none",
           f"version={sys.version.split()[0]}",
           f"executable={sys.executable}",
           f"library={shared_library()}",
           f"home={sys.base_prefix}",
           f"stdlib={sysconfig.get_paths()['stdlib']}"]
    # the module search path without the script's own folder and the working directory
    here = os.path.dirname(os.path.abspath(__file__))
    for entry in sys.path:
        if entry and os.path.abspath(entry) != here and os.path.exists(entry):
            out.append(f"path={entry}")
    return out


if __name__ == "__main__":
    print("\n".join(lines()))
