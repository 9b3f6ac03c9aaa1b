"""Build the project's FMUs with pythonfmu, bundling the ``fmus`` package source into resources/.

Each FMU's slave module has a file name of its own (two pythonfmu FMUs whose slave modules share a
name collide in one interpreter), and needs only a Python with the project's dependencies.
The FMUs that model the CSS are built from one constellation file, copied into their resources as
``css_constellation.toml``; an albedo map given at build time is bundled as ``albedo_map.<ext>``.
"""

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


def build_fmu(model, out_dir=DEFAULT_OUT, constellation=None, albedo_map=None):
    """Build one FMU (a key of :data:`SLAVES`) into ``out_dir``; return the path of the .fmu file.

    ``constellation``: a constellation TOML file or bundled name (default: 'paper-6x4');
    ``albedo_map``: a map file or catalogue name to bundle into CssAlbedo (default: none).
    """
    from pythonfmu.builder import FmuBuilder

    if model not in SLAVES:
        raise BuildError(f"unknown FMU {model!r}; the project builds {sorted(SLAVES)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    script = FMUS_DIR / SLAVES[model]
    saved_path = list(sys.path)
    # build into a temporary folder first, so a failed build never leaves a half-written FMU
    with tempfile.TemporaryDirectory(prefix="albedo_cosim_build_") as tmp:
        extras = Path(tmp) / "extras"
        extras.mkdir()
        files = _extras(model, extras, constellation, albedo_map)
        try:
            built = FmuBuilder.build_FMU(script, dest=Path(tmp) / "out",
                                         project_files=[FMUS_DIR, *files])
        except Exception as exc:
            raise BuildError(f"building {model} from {script} failed: {exc}") from exc
        finally:
            sys.path[:] = saved_path
        target = out_dir / f"{model}.fmu"
        shutil.move(str(built), str(target))
    return target


def build_all(out_dir=DEFAULT_OUT, constellation=None, albedo_map=None):
    """Build every FMU of the project into ``out_dir``; return {model: path}."""
    return {model: build_fmu(model, out_dir, constellation, albedo_map) for model in SLAVES}
