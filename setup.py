"""The C part of albedo-cosim: the loader that every FMU binary starts with (cosim/native).

Everything else is configured in pyproject.toml. The loader is compiled when the package is
installed (a C compiler is needed then, as for any package with a C extension); it is a plain
shared library that the FMU build copies into each FMU, not a module Python imports.
"""

from setuptools import Extension, setup


def loader(fmi_version):
    """The loader of FMI ``fmi_version`` FMUs: its forwarders and the shared start-up."""
    return Extension(f"cosim.native._fmi{fmi_version}_loader",
                     sources=[f"cosim/native/fmi{fmi_version}_loader.c", "cosim/native/loader.c"],
                     depends=["cosim/native/loader.h"], libraries=["dl", "pthread"],
                     extra_compile_args=["-std=c99", "-fvisibility=hidden"])


setup(ext_modules=[loader(2), loader(3)])
