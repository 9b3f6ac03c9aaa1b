"""Export a scenario as one FMI 2.0 co-simulation FMU (``albedo-cosim export-fmu``).

The system FMU holds, in its resources:
- ``system.toml``: the scenario resolved at export, a scenario file that needs nothing outside the
  FMU: every parameter as the master applies it (the epoch, each instance's derived seed, the
  ``[shared]`` values, the ``--set`` overrides), the connections, and each instance's FMU by a
  path relative to it;
- ``fmus/``: the FMUs of the scenario's instances. An albedo map the scenario names (a CssAlbedo
  instance's ``albedo_map_file``) is bundled into that instance's CssAlbedo FMU at export, so the
  FMU gives the same numbers without the data folder;
- private copies of this project's ``fmus`` and ``cosim`` packages: the slave
  (:mod:`cosim.runtime.system_slave`) steps the instances with the project's own master, so the
  execution order, the one-step delays and the values are those of ``albedo-cosim run``.

Like every FMU built here it carries the loader that starts its Python in a host without one
(:mod:`cosim.runtime.hostless`); the inner FMUs then find that Python in the process.
"""

import hashlib
import json
import math
import shutil
import tempfile
from pathlib import Path

from .build import (BuildError, FMUS_DIR, complete_model_description, private_name,
                    private_package, rewrite_imports)
from .master import Master, resolve_fmu
from .outputs import OutputFile
from .scenario import ScenarioError
from .system_slave import SYSTEM_FILE
from .validate import describe_all, input_files, preflight

COSIM_DIR = Path(__file__).resolve().parents[1]

#: what the system FMU's copy of the cosim package leaves out (analysis, CLI, C sources)
_COSIM_IGNORE = ("__pycache__", "*.pyc", "analysis", "scenarios", "cli.py", "*.so", "*.c", "*.h")


def _toml_value(value):
    """A TOML literal of a parameter value (str, bool, int, float, or a list of them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ScenarioError(f"export-fmu: parameter value {value!r} is not finite")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)                 # a TOML basic string: the same escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ScenarioError(f"export-fmu: cannot write the parameter value {value!r}")


def resolved_scenario(scenario, fmus, params):
    """The text of ``system.toml``: ``scenario`` with each instance's FMU at ``fmus[name]``
    (relative to the file) and its parameters ``params[name]`` ({scalar variable: value})."""
    lines = [f"# {scenario.name} as resolved by albedo-cosim export-fmu: every parameter as the",
             "# master applies it; the FMUs beside this file",
             f"name = {_toml_value(scenario.name)}",
             f"description = {_toml_value(scenario.description)}",
             f"epoch_utc = {_toml_value(scenario.epoch_utc)}",
             f"step_size = {_toml_value(float(scenario.step_size))}",
             f"stop_time = {_toml_value(float(scenario.stop_time))}",
             f"seed = {int(scenario.seed)}",
             # the export's own fallback to the embedded map (noted then) holds inside too
             f"allow_embedded_map = {_toml_value(bool(scenario.allow_embedded_map))}",
             "connections = [" + "".join(f"\n    {_toml_value(c.text)}," for c in
                                         scenario.connections) + "\n]", ""]
    for name in scenario.instances:
        lines += [f"[instances.{name}]", f"fmu = {_toml_value(fmus[name])}",
                  f"[instances.{name}.parameters]"]
        lines += [f"{_toml_value(var)} = {_toml_value(value)}"
                  for var, value in params[name].items()]
        lines.append("")
    return "\n".join(lines)


def _bundle_maps(scenario, params, paths, notes):
    """Rebuild each project CssAlbedo that names a map file with that map bundled, and clear its
    ``albedo_map_file`` (the FMU then reads its bundled map): the system FMU needs no data
    folder."""
    from fmus.css_albedo.data import resolve

    for name, spec in scenario.instances.items():
        given = params[name].get("albedo_map_file")
        if spec.fmu != "CssAlbedo" or not given:
            continue
        path = resolve(given)
        paths[name] = resolve_fmu(scenario, spec.fmu, albedo_map=str(path))
        params[name]["albedo_map_file"] = ""
        notes.append(f"{name}: albedo map {given} bundled into its CssAlbedo FMU")


def _cosim_digest():
    digest = hashlib.sha256()
    for path in sorted(COSIM_DIR.rglob("*.py")):
        if "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(COSIM_DIR)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def export_fmu(scenario, out, say=print):
    """Write ``scenario`` (loaded, overrides applied) as the system FMU ``out`` (a path, which must
    not exist yet, or an :class:`~cosim.runtime.outputs.OutputFile`); returns the notes (list of
    str)."""
    from .build import _shadowed
    out = out if isinstance(out, OutputFile) else OutputFile(out, option=None,
                                                             inputs=input_files(scenario))
    out.check()

    if _shadowed(2):
        raise BuildError("export-fmu: this process imported the copy of pythonfmu inside an FMU "
                         "it loaded; export from a fresh process (albedo-cosim export-fmu)")
    notes = []
    master = Master(scenario, None, say=notes.append)
    paths = {name: resolve_fmu(scenario, spec.fmu) for name, spec in scenario.instances.items()}
    for name, described in describe_all(paths).items():
        version = described.model_description.fmiVersion
        if not version.startswith("2."):
            raise ScenarioError(f"export-fmu: instance {name!r} is an FMI {version} FMU; the "
                                "system FMU holds FMI 2.0 FMUs")
    params = preflight(master, paths)           # every check of a run, before anything is built
    _bundle_maps(scenario, params, paths, notes)
    if scenario.tf:
        notes.append(f"not exported: [log] tf {sorted(scenario.tf)} (MCAP frames)")
    _build(scenario, paths, params, out)
    for line in notes:
        say(line)
    return notes


def _build(scenario, paths, params, out):
    """Stage the resources (the resolved scenario, the FMUs, the private packages, the slave
    script), build the FMU with pythonfmu, complete it and write it to ``out`` (an OutputFile)."""
    import sys

    from pythonfmu.builder import FmuBuilder

    from .build import isolated_imports

    fmus_name = private_name()
    cosim_name = f"albedo_cosim_cosim_{_cosim_digest()}"
    renames = {"fmus": fmus_name, "cosim": cosim_name}
    with tempfile.TemporaryDirectory(prefix="albedo_cosim_export_") as tmp:
        staging = Path(tmp) / "staging"
        inner = staging / "fmus"
        inner.mkdir(parents=True)
        relative = {name: f"fmus/{name}.fmu" for name in scenario.instances}
        for name, path in relative.items():
            shutil.copyfile(paths[name], staging / path)
        system = staging / SYSTEM_FILE
        system.write_text(resolved_scenario(scenario, relative, params))
        packages = [private_package(FMUS_DIR, staging / fmus_name, renames),
                    private_package(COSIM_DIR, staging / cosim_name, renames, _COSIM_IGNORE)]
        script = staging / f"albedo_cosim_system_{cosim_name[-12:]}.py"
        shutil.copyfile(COSIM_DIR / "runtime" / "system_slave.py", script)
        rewrite_imports(script, renames)
        saved_path = list(sys.path)
        try:
            with isolated_imports({fmus_name, cosim_name}, script.stem):
                built = FmuBuilder.build_FMU(script, dest=Path(tmp) / "out",
                                             project_files=[*packages, system, inner])
        except Exception as exc:
            raise BuildError(f"building the system FMU of {scenario.name} failed: {exc}") from exc
        finally:
            sys.path[:] = saved_path
        complete_model_description(built, strict_units=False)
        with out:
            out.open()
            with out.file() as f, open(built, "rb") as source:
                shutil.copyfileobj(source, f)
            out.commit()


__all__ = ["export_fmu", "resolved_scenario"]
