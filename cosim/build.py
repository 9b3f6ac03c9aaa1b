"""Build the project's FMUs with pythonfmu, bundling the ``fmus`` package source into resources/.

Each FMU's slave module has a file name of its own (two pythonfmu FMUs whose slave modules share a
name collide in one interpreter), and needs only a Python with the project's dependencies.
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
}

DEFAULT_OUT = Path("build") / "fmus"


class BuildError(RuntimeError):
    """An FMU could not be built; the message names the FMU and the cause."""


def build_fmu(model, out_dir=DEFAULT_OUT):
    """Build one FMU (a key of :data:`SLAVES`) into ``out_dir``; return the path of the .fmu file."""
    from pythonfmu.builder import FmuBuilder

    if model not in SLAVES:
        raise BuildError(f"unknown FMU {model!r}; the project builds {sorted(SLAVES)}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    script = FMUS_DIR / SLAVES[model]
    saved_path = list(sys.path)
    # build into a temporary name first, so a failed build never leaves a half-written FMU behind
    with tempfile.TemporaryDirectory(prefix="albedo_cosim_build_") as tmp:
        try:
            built = FmuBuilder.build_FMU(script, dest=tmp, project_files=[FMUS_DIR])
        except Exception as exc:
            raise BuildError(f"building {model} from {script} failed: {exc}") from exc
        finally:
            sys.path[:] = saved_path
        target = out_dir / f"{model}.fmu"
        shutil.move(str(built), str(target))
    return target


def build_all(out_dir=DEFAULT_OUT):
    """Build every FMU of the project into ``out_dir``; return {model: path}."""
    return {model: build_fmu(model, out_dir) for model in SLAVES}
