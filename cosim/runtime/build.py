"""Build the project's FMUs with pythonfmu, bundling the ``fmus`` package source into resources/.

An FMU runs only the code in its own resources, whatever the host has imported or installed: the
package is bundled under a private name, ``albedo_cosim_fmus_<digest>`` (a digest of its sources
and of this file), and its absolute imports of ``fmus`` are rewritten to that name; the slave
module is ``<script>_<digest>``. A host that imported another package called ``fmus`` (this
project installed, another version of it, anything else) cannot shadow it, and two different
builds of one FMU in one process each run their own code. An FMU needs only a Python with the
project's dependencies.
The FMUs that model the CSS are built from one constellation file, copied into their resources as
``css_constellation.toml``; an albedo map given at build time is bundled as ``albedo_map.<ext>``.
"""

import hashlib
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import fmus

FMUS_DIR = Path(fmus.__file__).resolve().parent

#: model name -> slave script, relative to the fmus package
SLAVES = {
    "OrbitEnvironment": "orbit_env/fmu_orbit_environment.py",
    "AttitudeTruth": "orbit_env/fmu_attitude_truth.py",
    "CssAlbedo": "css_albedo/fmu_css_albedo.py",
    "ArAlbedoEstimator": "estimators/fmu_ar_albedo_estimator.py",
    "AttitudeFilter": "estimators/fmu_attitude_filter.py",
}

#: the FMUs that carry the constellation
USES_CONSTELLATION = {"CssAlbedo", "ArAlbedoEstimator", "AttitudeFilter"}

DEFAULT_OUT = Path("build") / "fmus"


class BuildError(RuntimeError):
    """An FMU could not be built; the message names the FMU and the cause."""


def _extras(model, folder, constellation, albedo_map):
    """Files to bundle in ``model``'s resources, written into ``folder``; returns their paths."""
    from fmus.css_albedo.constellation import Constellation
    from fmus.css_albedo.fmu_css_albedo import CONSTELLATION_FILE, MAP_STEM
    from fmus.css_albedo.maps import AlbedoMap

    files = []
    if model in USES_CONSTELLATION:
        source = Constellation.from_toml(constellation) if constellation else Constellation.default()
        target = Path(folder) / CONSTELLATION_FILE
        target.write_text(source.to_toml())
        files.append(target)
        if albedo_map and model == "CssAlbedo":
            AlbedoMap.from_file(albedo_map)              # refuse a bad map at build time
            from fmus.css_albedo.data import resolve
            path = resolve(albedo_map)
            target = Path(folder) / (MAP_STEM + path.suffix.lower())
            shutil.copyfile(path, target)
            files.append(target)
    return files


def _check_inputs(model, constellation, albedo_map):
    """Read the constellation and the map ``model`` would bundle (ConstellationError,
    AlbedoMapError, DataError on a bad one)."""
    from fmus.css_albedo.constellation import Constellation
    from fmus.css_albedo.maps import AlbedoMap

    if model in USES_CONSTELLATION and constellation:
        Constellation.from_toml(constellation)
    if albedo_map and model == "CssAlbedo":
        AlbedoMap.from_file(albedo_map)


def source_digest():
    """12 hex digits over the ``fmus`` package's sources, this build module and the pythonfmu
    version: the private name of an FMU's code, and part of the FMU cache's key."""
    from importlib import metadata

    digest = hashlib.sha256()
    for path in sorted(FMUS_DIR.rglob("*.py")) + sorted(FMUS_DIR.rglob("*.toml")) + \
            sorted(FMUS_DIR.rglob("*.shc")):
        if "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(FMUS_DIR)).encode())
            digest.update(path.read_bytes())
    digest.update(Path(__file__).read_bytes())
    try:
        digest.update(metadata.version("pythonfmu").encode())
    except metadata.PackageNotFoundError:
        pass
    return digest.hexdigest()[:12]


_IMPORT = re.compile(r"^(\s*)(from|import) fmus(?=[\s.])", re.M)


def _private_copy(staging, model):
    """Copy the package into ``staging`` under its private name, imports rewritten; returns
    (the package folder, the slave script with its private module name)."""
    digest = source_digest()
    name = f"albedo_cosim_fmus_{digest}"
    package = Path(staging) / name
    shutil.copytree(FMUS_DIR, package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for path in package.rglob("*.py"):
        text = path.read_text()
        new = _IMPORT.sub(lambda m: f"{m.group(1)}{m.group(2)} {name}", text)
        if new != text:
            path.write_text(new)
    original = package / SLAVES[model]
    script = Path(staging) / f"{original.stem}_{digest}.py"
    shutil.copyfile(original, script)
    return package, script


def _forget(package, module):
    """Drop the private package and the slave module from ``sys.modules`` (a build imports them
    from a temporary copy, which is gone afterwards)."""
    for name in [n for n in sys.modules if n == module or n.split(".")[0] == package]:
        del sys.modules[name]


def _shadowed():
    """True when the ``pythonfmu`` this process would build with is not the installed package.

    Every pythonfmu FMU carries a copy of pythonfmu (without its binaries) in its resources and
    puts that folder first on sys.path when it is loaded; a process that loaded an FMU (or was
    spawned by one and inherited its sys.path, as Dask workers are) may import that copy, which
    would build FMUs with no binaries. Such a process builds in a fresh interpreter instead."""
    import importlib.util
    from importlib import metadata

    spec = importlib.util.find_spec("pythonfmu")
    try:
        installed = Path(str(metadata.distribution("pythonfmu").locate_file("pythonfmu"))).resolve()
    except metadata.PackageNotFoundError:
        raise BuildError("pythonfmu is not installed: pip install pythonfmu==0.7.0") from None
    return spec is None or Path(spec.origin).resolve().parent != installed


def _build_in_subprocess(model, out_dir, constellation, albedo_map):
    import subprocess

    command = [sys.executable, "-m", "cosim.runtime.build", model, str(out_dir),
               constellation or "", str(albedo_map or "")]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(command, capture_output=True, text=True, env=env,
                          cwd=tempfile.gettempdir())
    if done.returncode != 0:
        raise BuildError(f"building {model} in a fresh interpreter failed: {done.stderr.strip()}")
    return Path(out_dir) / f"{model}.fmu"


def build_fmu(model, out_dir=DEFAULT_OUT, constellation=None, albedo_map=None):
    """Build one FMU (a key of :data:`SLAVES`) into ``out_dir``; return the path of the .fmu file.

    ``constellation``: a constellation TOML file or bundled name (default: 'paper-6x4');
    ``albedo_map``: a map file or catalogue name to bundle into CssAlbedo (default: none).
    """
    if model not in SLAVES:
        raise BuildError(f"unknown FMU {model!r}; the project builds {sorted(SLAVES)}")
    if _shadowed():
        # refuse bad inputs here, with their own errors, before handing over to a fresh process
        _check_inputs(model, constellation, albedo_map)
        return _build_in_subprocess(model, out_dir, constellation, albedo_map)
    from pythonfmu.builder import FmuBuilder

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    saved_path = list(sys.path)
    # build into a temporary folder first, so a failed build never leaves a half-written FMU
    with tempfile.TemporaryDirectory(prefix="albedo_cosim_build_") as tmp:
        extras = Path(tmp) / "extras"
        extras.mkdir()
        files = _extras(model, extras, constellation, albedo_map)
        staging = Path(tmp) / "staging"
        staging.mkdir()
        package, script = _private_copy(staging, model)
        _forget(package.name, script.stem)
        try:
            built = FmuBuilder.build_FMU(script, dest=Path(tmp) / "out",
                                         project_files=[package, *files],
                                         canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        except Exception as exc:
            raise BuildError(f"building {model} from {script} failed: {exc}") from exc
        finally:
            sys.path[:] = saved_path
            _forget(package.name, script.stem)    # pythonfmu imported them from the staging copy
        complete_model_description(built)
        target = out_dir / f"{model}.fmu"
        shutil.move(str(built), str(target))
    return target


def complete_model_description(fmu_path):
    """Rewrite the FMU's modelDescription.xml with what pythonfmu 0.7.0 leaves out:
    UnitDefinitions and a ``unit`` on every Real (from the ``[unit]`` its description starts
    with, checked against :data:`fmus.common.units.UNITS`), and ModelStructure/InitialUnknowns
    (every output is calculated during initialisation)."""
    import xml.etree.ElementTree as ET
    import zipfile

    from fmus.common.units import UNITS, unit_of_description

    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as z:
        members = {info.filename: z.read(info.filename) for info in z.infolist()}
    root = ET.fromstring(members["modelDescription.xml"])
    identifier = root.find("CoSimulation").get("modelIdentifier")
    if f"binaries/linux64/{identifier}.so" not in members:
        raise BuildError(f"{fmu_path.name}: pythonfmu wrote no binaries/linux64/{identifier}.so")
    variables = root.find("ModelVariables")
    used, outputs = [], []
    for index, var in enumerate(variables.findall("ScalarVariable"), start=1):
        real = var.find("Real")
        if var.get("causality") == "output":
            outputs.append(index)
        if real is None:
            continue
        unit = unit_of_description(var.get("description"))
        if unit not in UNITS:
            raise BuildError(f"{fmu_path.name}: variable {var.get('name')} has unit {unit!r}, "
                             f"which fmus/common/units.py does not define")
        real.set("unit", unit)
        if unit not in used:
            used.append(unit)
    definitions = ET.Element("UnitDefinitions")
    for unit in used:
        exponents, factor = UNITS[unit]
        element = ET.SubElement(definitions, "Unit", name=unit)
        if exponents is not None:
            base = ET.SubElement(element, "BaseUnit", {k: str(v) for k, v in exponents.items()})
            if factor != 1.0:
                base.set("factor", repr(factor))
    children = list(root)
    # FMI 2.0 order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
    position = next(i for i, child in enumerate(children) if child.tag == "CoSimulation") + 1
    root.insert(position, definitions)
    structure = root.find("ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    if outputs:
        initial = ET.SubElement(structure, "InitialUnknowns")
        for index in outputs:
            ET.SubElement(initial, "Unknown", index=str(index))
    ET.indent(root)
    members["modelDescription.xml"] = (b'<?xml version="1.0" encoding="UTF-8"?>\n'
                                       + ET.tostring(root, encoding="utf-8"))
    tmp = fmu_path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    tmp.replace(fmu_path)


def build_all(out_dir=DEFAULT_OUT, constellation=None, albedo_map=None):
    """Build every FMU of the project into ``out_dir``; return {model: path}."""
    return {model: build_fmu(model, out_dir, constellation, albedo_map) for model in SLAVES}


if __name__ == "__main__":          # python -m cosim.runtime.build MODEL OUT_DIR [CONSTELLATION] [MAP]
    args = sys.argv[1:] + ["", ""]
    print(build_fmu(args[0], args[1], args[2] or None, args[3] or None))
