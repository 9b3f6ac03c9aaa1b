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

``fmi_version=3`` builds FMI 3.0 co-simulation FMUs with pythonfmu3 from the same slave classes:
the private copy is ``albedo_cosim_fmus3_<digest>`` with ``FMI_VERSION = 3`` written into its
``_fmi.py`` (vectors become arrays, :mod:`fmus.slavekit3`), and the slave script is a two-line
subclass that adds pythonfmu3's ``Fmi3Slave`` (which pythonfmu3 looks for by name).
"""

import contextlib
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

#: FMI version -> (the builder package, its distribution name on the package index)
BUILDERS = {2: ("pythonfmu", "pythonfmu==0.7.0"), 3: ("pythonfmu3", "pythonfmu3==0.3.4")}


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


def _check_version(fmi_version):
    if fmi_version not in BUILDERS:
        raise BuildError(f"fmi_version={fmi_version!r}: the project builds FMI 2 (pythonfmu) or "
                         "FMI 3 (pythonfmu3)")
    return BUILDERS[fmi_version]


def source_digest(fmi_version=2):
    """12 hex digits over the ``fmus`` package's sources, this build module and the version of
    the builder (pythonfmu, or pythonfmu3 for ``fmi_version`` 3): the private name of an FMU's
    code, and part of the FMU cache's key."""
    from importlib import metadata

    digest = hashlib.sha256()
    for path in sorted(FMUS_DIR.rglob("*.py")) + sorted(FMUS_DIR.rglob("*.toml")) + \
            sorted(FMUS_DIR.rglob("*.shc")):
        if "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(FMUS_DIR)).encode())
            digest.update(path.read_bytes())
    digest.update(Path(__file__).read_bytes())
    builder = _check_version(fmi_version)[0]
    if fmi_version != 2:
        digest.update(f"FMI {fmi_version}".encode())
    try:
        digest.update(metadata.version(builder).encode())
    except metadata.PackageNotFoundError:
        pass
    return digest.hexdigest()[:12]


def private_package(source, target, renames, ignore=("__pycache__", "*.pyc")):
    """Copy the package folder ``source`` to ``target`` and rewrite, in every module, the absolute
    imports of each top-level package of ``renames`` ({"fmus": "albedo_cosim_fmus_<digest>"})
    to its private name; returns ``target``."""
    shutil.copytree(source, target, ignore=shutil.ignore_patterns(*ignore))
    for path in Path(target).rglob("*.py"):
        rewrite_imports(path, renames)
    return Path(target)


def rewrite_imports(path, renames):
    """Rewrite the absolute imports of the packages ``renames`` names in the module ``path``."""
    text = path.read_text()
    new = text
    for old, name in renames.items():
        # 'import fmus' binds the name fmus: keep it bound
        new = re.sub(rf"^(\s*)import {old}[ \t]*$", rf"\g<1>import {name} as {old}", new,
                     flags=re.M)
        new = re.sub(rf"^(\s*)(from|import) {old}(?=[\s.])", rf"\g<1>\g<2> {name}", new,
                     flags=re.M)
    if new != text:
        path.write_text(new)


def private_name(fmi_version=2):
    """The private name of the ``fmus`` package inside an FMU of this build."""
    digest = source_digest(fmi_version)
    return f"albedo_cosim_fmus_{digest}" if fmi_version == 2 else f"albedo_cosim_fmus3_{digest}"


_FMI3_SCRIPT = '''"""{model} as an FMI 3.0 slave (written by albedo-cosim's build)."""
from pythonfmu3 import Fmi3Slave
from {package}.{module} import {model} as _{model}


class {model}(_{model}, Fmi3Slave):
    """{model} (FMI 3.0)."""
'''


def _private_copy(staging, model, fmi_version=2):
    """Copy the package into ``staging`` under its private name, imports rewritten; returns
    (the package folder, the slave script with its private module name)."""
    digest = source_digest(fmi_version)
    name = private_name(fmi_version)
    package = private_package(FMUS_DIR, Path(staging) / name, {"fmus": name})
    original = package / SLAVES[model]
    if fmi_version == 2:
        script = Path(staging) / f"{original.stem}_{digest}.py"
        shutil.copyfile(original, script)
        return package, script
    (package / "_fmi.py").write_text((package / "_fmi.py").read_text().replace(
        "FMI_VERSION = 2", "FMI_VERSION = 3"))
    script = Path(staging) / f"{original.stem}_fmi3_{digest}.py"
    module = SLAVES[model][:-3].replace("/", ".")
    script.write_text(_FMI3_SCRIPT.format(model=model, package=name, module=module))
    return package, script


def _forget(packages, module):
    """Drop the private ``packages`` and the slave ``module`` from ``sys.modules``; returns what
    was dropped ({name: module})."""
    names = [n for n in sys.modules if n == module or n.split(".")[0] in packages]
    return {name: sys.modules.pop(name) for name in names}


@contextlib.contextmanager
def isolated_imports(packages, module):
    """While a build imports the private ``packages`` and the slave ``module`` from its staging
    copy (pythonfmu instantiates the slave class), keep them apart from the same names imported
    by FMUs this process hosts: those are set aside before and put back after, and the staging
    copy's modules are dropped (their folder is gone after the build)."""
    hosted = _forget(packages, module)
    try:
        yield
    finally:
        _forget(packages, module)
        sys.modules.update(hosted)


def _shadowed(fmi_version=2):
    """True when the ``pythonfmu`` (``pythonfmu3``) this process would build with is not the
    installed package.

    Every pythonfmu FMU carries a copy of pythonfmu (without its binaries) in its resources and
    puts that folder first on sys.path when it is loaded; a process that loaded an FMU (or was
    spawned by one and inherited its sys.path, as Dask workers are) may import that copy, which
    would build FMUs with no binaries. Such a process builds in a fresh interpreter instead."""
    import importlib.util
    from importlib import metadata

    builder, requirement = _check_version(fmi_version)
    spec = importlib.util.find_spec(builder)
    try:
        installed = Path(str(metadata.distribution(builder).locate_file(builder))).resolve()
    except metadata.PackageNotFoundError:
        raise BuildError(f"{builder} is not installed (FMI {fmi_version} FMUs): pip install "
                         f"{requirement}") from None
    return spec is None or Path(spec.origin).resolve().parent != installed


def _build_in_subprocess(model, out_dir, constellation, albedo_map, fmi_version=2):
    import subprocess

    command = [sys.executable, "-m", "cosim.runtime.build", model, str(out_dir),
               constellation or "", str(albedo_map or ""), str(fmi_version)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(command, capture_output=True, text=True, env=env,
                          cwd=tempfile.gettempdir())
    if done.returncode != 0:
        raise BuildError(f"building {model} in a fresh interpreter failed: {done.stderr.strip()}")
    return Path(out_dir) / f"{model}.fmu"


def build_fmu(model, out_dir=DEFAULT_OUT, constellation=None, albedo_map=None, fmi_version=2):
    """Build one FMU (a key of :data:`SLAVES`) into ``out_dir``; return the path of the .fmu file.

    ``constellation``: a constellation TOML file or bundled name (default: 'paper-6x4');
    ``albedo_map``: a map file or catalogue name to bundle into CssAlbedo (default: none);
    ``fmi_version``: 2 (pythonfmu, the default) or 3 (pythonfmu3).
    """
    if model not in SLAVES:
        raise BuildError(f"unknown FMU {model!r}; the project builds {sorted(SLAVES)}")
    _check_version(fmi_version)
    if _shadowed(fmi_version):
        # refuse bad inputs here, with their own errors, before handing over to a fresh process
        _check_inputs(model, constellation, albedo_map)
        return _build_in_subprocess(model, out_dir, constellation, albedo_map, fmi_version)
    if fmi_version == 3:
        from pythonfmu3.builder import FmuBuilder
        options = dict(canGetAndSetFMUState=True, canSerializeFMUState=True,
                       canHandleVariableCommunicationStepSize=True, needsExecutionTool=True)
    else:
        from pythonfmu.builder import FmuBuilder
        options = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True)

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
        package, script = _private_copy(staging, model, fmi_version)
        try:
            with isolated_imports({package.name}, script.stem):
                built = FmuBuilder.build_FMU(script, dest=Path(tmp) / "out",
                                             project_files=[package, *files], **options)
        except Exception as exc:
            raise BuildError(f"building {model} from {script} failed: {exc}") from exc
        finally:
            sys.path[:] = saved_path
        (complete_model_description if fmi_version == 2 else complete_model_description3)(built)
        target = out_dir / f"{model}.fmu"
        shutil.move(str(built), str(target))
    return target


def _rewrite_model_description(fmu_path, edit):
    """Parse the FMU's modelDescription.xml, let ``edit(root, members)`` change it, write it back
    (through a temporary file, so a failure leaves the FMU as it was)."""
    import xml.etree.ElementTree as ET
    import zipfile

    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as z:
        members = {info.filename: z.read(info.filename) for info in z.infolist()}
    root = ET.fromstring(members["modelDescription.xml"])
    edit(root, members)
    ET.indent(root)
    members["modelDescription.xml"] = (b'<?xml version="1.0" encoding="UTF-8"?>\n'
                                       + ET.tostring(root, encoding="utf-8"))
    tmp = fmu_path.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    tmp.replace(fmu_path)


def _set_units(fmu_name, variables, strict=True):
    """Give the type element of every (variable element, its Real/Float64 element or None) of
    ``variables`` the unit the variable's description starts with; return the units used.
    ``strict``: a unit :data:`fmus.common.units.UNITS` does not define is an error (else the
    variable is left without a unit: a foreign FMU's variable in a system FMU)."""
    from fmus.common.units import UNITS, unit_of_description

    used = []
    for var, real in variables:
        if real is None:
            continue
        unit = unit_of_description(var.get("description"))
        if unit not in UNITS and not strict:
            continue
        if unit not in UNITS:
            raise BuildError(f"{fmu_name}: variable {var.get('name')} has unit {unit!r}, "
                             f"which fmus/common/units.py does not define")
        real.set("unit", unit)
        if unit not in used:
            used.append(unit)
    return used


def _insert_unit_definitions(root, used):
    """UnitDefinitions of the units ``used``, right after the CoSimulation element (FMI 2 and 3:
    CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...)."""
    import xml.etree.ElementTree as ET

    from fmus.common.units import UNITS

    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    definitions = ET.Element("UnitDefinitions")
    for unit in used:
        exponents, factor = UNITS[unit]
        element = ET.SubElement(definitions, "Unit", name=unit)
        if exponents is not None:
            base = ET.SubElement(element, "BaseUnit", {k: str(v) for k, v in exponents.items()})
            if factor != 1.0:
                base.set("factor", repr(factor))
    children = list(root)
    position = next(i for i, child in enumerate(children) if child.tag == "CoSimulation") + 1
    root.insert(position, definitions)


def _run_without_python_host(root, members, identifier, fmi_version):
    """The loader in place of the builder's binary, the environment recorded in the resources,
    and the description saying what a host needs (:mod:`cosim.runtime.hostless`)."""
    from ..native import LoaderMissing
    from .hostless import HostlessError, install_loader, needs, python_record

    try:
        record = python_record()
        install_loader(members, identifier, fmi_version, record)
    except (HostlessError, LoaderMissing, OSError) as exc:
        raise BuildError(f"{identifier}: {exc}") from exc
    description = root.get("description", "").rstrip(".")
    root.set("description", f"{description}. {needs(record)}" if description else needs(record))


def complete_model_description(fmu_path, strict_units=True):
    """Rewrite the FMU's modelDescription.xml with what pythonfmu 0.7.0 leaves out:
    UnitDefinitions and a ``unit`` on every Real (from the ``[unit]`` its description starts
    with, checked against :data:`fmus.common.units.UNITS`; ``strict_units=False`` leaves a
    variable with another unit without one), and ModelStructure/InitialUnknowns (every output is
    calculated during initialisation); and the loader that runs the FMU in any host."""
    import xml.etree.ElementTree as ET

    fmu_path = Path(fmu_path)

    def edit(root, members):
        identifier = root.find("CoSimulation").get("modelIdentifier")
        if f"binaries/linux64/{identifier}.so" not in members:
            raise BuildError(f"{fmu_path.name}: pythonfmu wrote no binaries/linux64/{identifier}.so")
        _run_without_python_host(root, members, identifier, 2)
        scalars = root.find("ModelVariables").findall("ScalarVariable")
        _insert_unit_definitions(root, _set_units(fmu_path.name,
                                                  [(v, v.find("Real")) for v in scalars],
                                                  strict_units))
        outputs = [i for i, var in enumerate(scalars, start=1) if var.get("causality") == "output"]
        structure = root.find("ModelStructure")
        for old in structure.findall("InitialUnknowns"):
            structure.remove(old)
        if outputs:
            initial = ET.SubElement(structure, "InitialUnknowns")
            for index in outputs:
                ET.SubElement(initial, "Unknown", index=str(index))

    _rewrite_model_description(fmu_path, edit)


def complete_model_description3(fmu_path):
    """Rewrite an FMI 3.0 FMU's modelDescription.xml: the ``unit`` of every Float64 from its
    description (checked against :data:`fmus.common.units.UNITS`) and the UnitDefinitions, which
    pythonfmu3 writes only for units registered by hand."""
    fmu_path = Path(fmu_path)

    def edit(root, members):
        identifier = root.find("CoSimulation").get("modelIdentifier")
        if f"binaries/x86_64-linux/{identifier}.so" not in members:
            raise BuildError(f"{fmu_path.name}: pythonfmu3 wrote no "
                             f"binaries/x86_64-linux/{identifier}.so")
        _run_without_python_host(root, members, identifier, 3)
        floats = root.find("ModelVariables").findall("Float64")
        _insert_unit_definitions(root, _set_units(fmu_path.name, [(v, v) for v in floats]))

    _rewrite_model_description(fmu_path, edit)


def build_all(out_dir=DEFAULT_OUT, constellation=None, albedo_map=None, fmi_version=2):
    """Build every FMU of the project into ``out_dir``; return {model: path}."""
    return {model: build_fmu(model, out_dir, constellation, albedo_map, fmi_version)
            for model in SLAVES}


if __name__ == "__main__":   # python -m cosim.runtime.build MODEL OUT_DIR [CONSTELLATION] [MAP] [FMI]
    args = sys.argv[1:] + ["", "", ""]
    print(build_fmu(args[0], args[1], args[2] or None, args[3] or None, int(args[4] or 2)))
