"""The project's FMUs, built once per source version and build options, then reused.

The cache key is a SHA-256 over the ``fmus`` package's files, ``cosim/runtime/build.py``, the FMI
version and its builder's version (pythonfmu or pythonfmu3, :func:`cosim.runtime.build.source_digest`),
the compiled loader and the Python environment an FMU records for hosts without Python
(:func:`cosim.runtime.hostless.loader_digest`: an FMU built in one environment is not reused in
another), the constellation text and the albedo map's content. The cache lives in ``$ALBEDO_COSIM_FMU_CACHE``, else
``$XDG_CACHE_HOME/albedo-cosim/fmus`` (default ``~/.cache/albedo-cosim/fmus``).
"""

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

from .build import SLAVES, build_fmu, source_digest


def cache_root():
    env = os.environ.get("ALBEDO_COSIM_FMU_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "albedo-cosim" / "fmus"


_KEYS = {}


def _stamp(path):
    """(mtime, size) of an existing file, else the name itself (a bundled or catalogue name)."""
    try:
        st = os.stat(path)
        return (st.st_mtime_ns, st.st_size)
    except (OSError, TypeError, ValueError):
        return path


def _key(constellation, albedo_map, fmi_version=2):
    """The cache key, computed once per process for the same options and input files (hashing the
    sources took about 16 ms, for every instance of every run)."""
    memo = (constellation, albedo_map, fmi_version, _stamp(constellation), _stamp(albedo_map),
            os.environ.get("ALBEDO_COSIM_DATA"))
    if memo not in _KEYS:
        _KEYS[memo] = _compute_key(constellation, albedo_map, fmi_version)
    return _KEYS[memo]


def _compute_key(constellation, albedo_map, fmi_version=2):
    from fmus.css_albedo.constellation import Constellation
    from fmus.css_albedo.data import resolve

    from .hostless import loader_digest

    digest = hashlib.sha256(source_digest(fmi_version).encode())  # sources, build.py, builder
    digest.update(loader_digest(fmi_version))
    source = Constellation.from_toml(constellation) if constellation else Constellation.default()
    digest.update(source.to_toml().encode())
    if albedo_map:
        digest.update(resolve(albedo_map).read_bytes())
    return digest.hexdigest()[:20]


def project_fmu(model, constellation=None, albedo_map=None, fmi_version=2):
    """Path of the project FMU ``model`` for these build options (FMI ``fmi_version``), building
    it if needed."""
    folder = cache_root() / _key(constellation, albedo_map, fmi_version)
    target = folder / f"{model}.fmu"
    if target.is_file():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".build_") as tmp:
        built = build_fmu(model, tmp, constellation, albedo_map, fmi_version)
        shutil.move(str(built), str(target))          # atomic within the folder
    return target


def is_project_fmu(name):
    return name in SLAVES
