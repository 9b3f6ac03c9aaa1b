"""FMUs that other tools can import: clean validation, units everywhere, saved state that replays."""

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.runtime.fmi import FmuError, FmuInstance, open_instance

MODELS = ["OrbitEnvironment", "AttitudeTruth", "CssAlbedo", "ArAlbedoEstimator", "AttitudeFilter"]


@pytest.mark.parametrize("model", MODELS)
def test_validation_reports_no_problem_and_every_real_has_a_unit(fmu_dir, model):
    path = str(fmu_dir / f"{model}.fmu")
    assert validate_fmu(path) == []
    md = read_model_description(path)
    missing = [v.name for v in md.modelVariables if v.type == "Real" and not v.unit]
    assert not missing, missing
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    units = {u.name for u in md.unitDefinitions}
    assert {v.unit for v in md.modelVariables if v.type == "Real"} <= units


# inputs that keep each FMU busy (the others stay at their start values)
INPUTS = {
    "AttitudeTruth": {"B_N[1]": 2e-5, "B_N[2]": -1e-5, "B_N[3]": 3e-5},
    "CssAlbedo": {"r_BN_N[1]": 6.0e6, "r_BN_N[2]": 3.0e6, "r_BN_N[3]": 2.0e6,
                  "r_SN_N[1]": 1.4e11, "r_SN_N[2]": 5e10, "sigma_BN[1]": 0.2},
    "ArAlbedoEstimator": {"y_css_B[1]": 1.2, "y_css_B[2]": 0.4, "sigma_BN[3]": 0.1},
    "AttitudeFilter": {"omega_meas_B[1]": 0.05, "omega_meas_B[2]": -0.03, "y_corr_B[1]": 1.0,
                       "B_meas_B[1]": 2e-5, "B_N[2]": 2e-5, "sigma_BN_ref[1]": 0.1},
}
PARAMS = {"AttitudeTruth": {"random_attitude_0": True, "seed": 4}, "CssAlbedo": {"seed": 3,
          "albedo_model": "constant"}, "AttitudeFilter": {"seed": 2}}


def _outputs(fmu):
    names = [v.name for v in fmu.model_description.modelVariables if v.causality == "output"]
    return fmu.get(names)


def _steps(fmu, k0, n):
    for k in range(k0, k0 + n):
        fmu.set({name: value * (1 + 0.01 * k) for name, value in INPUTS.get(fmu.name, {}).items()})
        fmu.step(float(k), 1.0)
    return _outputs(fmu)


@pytest.mark.parametrize("fmi_version", [2, 3])
@pytest.mark.parametrize("model", MODELS)
def test_save_step_restore_step_replays_bit_for_bit(request, model, fmi_version):
    """FMI 2.0 and FMI 3.0 (whose arrays the instance sets and reads element by element)."""
    folder = request.getfixturevalue("fmu_dir" if fmi_version == 2 else "fmu3_dir")
    path = folder / f"{model}.fmu"
    with open_instance(path, model) as fmu, open_instance(path, model) as other:
        assert fmu.FMI_VERSION == fmi_version
        for f in (fmu, other):
            f.set({**PARAMS.get(model, {}), **INPUTS.get(model, {})})
            f.initialize(0.0, 100.0)
        _steps(fmu, 0, 5)
        state = fmu.get_state()
        blob = fmu.serialize_state(state)
        first = _steps(fmu, 5, 5)
        fmu.set_state(state)
        again = _steps(fmu, 5, 5)
        assert again == first
        # the serialised state restores into another instance of the same FMU
        other.set_state(other.deserialize_state(blob))
        assert _steps(other, 5, 5) == first
        fmu.free_state(state)
        assert np.all(np.isfinite(first))


def test_a_state_from_another_fmu_is_refused(fmu_dir):
    with FmuInstance(fmu_dir / "OrbitEnvironment.fmu", "orbit") as orbit, \
            FmuInstance(fmu_dir / "CssAlbedo.fmu", "css") as css:
        orbit.initialize(0.0, 10.0)
        css.initialize(0.0, 10.0)
        blob = orbit.serialize_state(orbit.get_state())
        with pytest.raises(FmuError) as info:
            css.set_state(css.deserialize_state(blob))
        assert "comes from OrbitEnvironment" in str(info.value), info.value.log


SHADOW = """
import os, sys, tempfile, zipfile
from cosim.runtime.build import build_fmu
good = build_fmu("OrbitEnvironment", tempfile.mkdtemp())
folder = tempfile.mkdtemp()
zipfile.ZipFile(good).extractall(folder)
# what a process that loaded an FMU (or a Dask worker spawned by one) sees: the FMU's bundled
# copy of pythonfmu first on sys.path, not yet imported
sys.path.insert(0, os.path.join(folder, "resources"))
for name in [m for m in sys.modules if m.startswith("pythonfmu")]:
    del sys.modules[name]
out = build_fmu("AttitudeFilter", tempfile.mkdtemp())
print(sorted(n for n in zipfile.ZipFile(out).namelist() if n.startswith("binaries/linux64/")))
"""


def test_builds_in_a_process_whose_sys_path_holds_an_fmus_copy_of_pythonfmu_have_binaries():
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", SHADOW], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert "binaries/linux64/AttitudeFilter.so" in run.stdout, run.stdout
