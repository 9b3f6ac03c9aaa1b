"""OrbitEnvironment and AttitudeTruth built as real FMUs and simulated with FMPy."""

import re
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from cosim.runtime.fmi import FmuDiscard, FmuInstance, UnsafeArchiveError, safe_extract

from fmus.orbit_env.environment import OrbitEnvironmentCore
from fmus.orbit_env.truth import AttitudeTruthCore


def _names(md, prefix, n):
    return [f"{prefix}[{i}]" for i in range(1, n + 1)]


@pytest.mark.parametrize("model", ["OrbitEnvironment", "AttitudeTruth"])
def test_fmu_layout_units_in_descriptions_and_unique_module(fmu_dir, model):
    path = fmu_dir / f"{model}.fmu"
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        module = z.read("resources/slavemodule.txt").decode()
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert "binaries/linux64/" + model + ".so" in names
    # the package under its private, versioned name (hermetic FMUs, cosim/runtime/build.py)
    assert any(re.match(r"resources/albedo_cosim_fmus_[0-9a-f]{12}/common/", n) for n in names), \
        "fmus package not bundled under its private name"
    assert not any(n.startswith("resources/fmus/") for n in names)
    assert re.fullmatch(r"fmu_\w+_[0-9a-f]{12}", module), module
    md = read_model_description(str(path))
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.description and v.description.startswith("["), (v.name, v.description)
    assert root.get("fmiVersion") == "2.0"


def test_one_orbit_through_fmpy_equals_the_core(fmu_dir):
    result = simulate_fmu(str(fmu_dir / "OrbitEnvironment.fmu"), stop_time=5940.0, step_size=10.0,
                          output_interval=10.0,
                          output=_names(None, "r_BN_N", 3) + _names(None, "B_N", 3)
                          + ["shadow", "gmst"] + _names(None, "sHat_N", 3))
    assert len(result) == 595
    core = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    for k in (0, 1, 100, 594):
        t = result["time"][k]
        assert t == pytest.approx(10.0 * k)
        expected = core.evaluate(t)
        for name in ("r_BN_N", "B_N", "sHat_N"):
            got = [result[f"{name}[{i}]"][k] for i in (1, 2, 3)]
            assert np.allclose(got, expected[name], rtol=1e-12, atol=0), (name, t, got)
        assert result["shadow"][k] == expected["shadow"][0]
    # the paper orbit (default mean elements, RAAN 60 deg) sees an eclipse every orbit
    assert 0.25 < np.mean(result["shadow"] == 0.0) < 0.45
    r = np.sqrt(sum(result[f"r_BN_N[{i}]"] ** 2 for i in (1, 2, 3)))
    assert 700e3 < (r.min() - 6378137.0) and (r.max() - 6378137.0) < 760e3


def test_attitude_truth_through_fmpy_equals_the_core_bit_for_bit(fmu_dir):
    b_N = (2e-5, -1e-5, 3e-5)
    t = np.arange(0.0, 61.0)
    signal = np.array([(ti, *b_N) for ti in t],
                      dtype=[("time", float), ("B_N[1]", float), ("B_N[2]", float), ("B_N[3]", float)])
    outputs = _names(None, "sigma_BN", 3) + _names(None, "omega_meas_B", 3) + _names(None, "B_meas_B", 3)
    result = simulate_fmu(str(fmu_dir / "AttitudeTruth.fmu"), stop_time=60.0, step_size=1.0,
                          output_interval=1.0, input=signal, output=outputs,
                          start_values={"seed": 9, "random_attitude_0": True,
                                        "I_B[1,2]": 0.001, "I_B[2,1]": 0.001})
    core = AttitudeTruthCore(seed=9, random_attitude_0=True,
                             I_B=((0.055, 0.001, 0.0), (0.001, 0.055, 0.0), (0.0, 0.0, 0.017)))
    rows = [dict(core.sample(b_N))] + [dict(core.step(1.0, b_N)) for _ in range(60)]
    for k in (0, 1, 30, 60):
        for name in ("sigma_BN", "omega_meas_B", "B_meas_B"):
            got = [result[f"{name}[{i}]"][k] for i in (1, 2, 3)]
            assert got == rows[k][name], (name, k, got, rows[k][name])


def _failing_run(fmu, **kwargs):
    messages = []

    def logger(component, instance, status, category, message):
        messages.append(message.decode(errors="replace"))

    with pytest.raises(FMICallException):
        simulate_fmu(str(fmu), debug_logging=True, logger=logger, **kwargs)
    return "\n".join(messages)


def test_bad_tle_fails_initialisation_with_the_reason_in_the_log(fmu_dir):
    line1 = "1 25544U 98067A   18152.50000000  .00001635  00000-0  32255-4 0  9991"
    line2 = "2 25544  51.6401 106.5447 0003822 180.3325 283.5367 15.54008439116170"
    log = _failing_run(fmu_dir / "OrbitEnvironment.fmu", stop_time=10.0, step_size=1.0,
                       start_values={"tle_line1": line1, "tle_line2": line2})
    assert "tle_line1 checksum is 1 but the line sums to" in log, log


def test_epoch_outside_igrf_fails_initialisation(fmu_dir):
    log = _failing_run(fmu_dir / "OrbitEnvironment.fmu", stop_time=10.0, step_size=1.0,
                       start_values={"epoch_utc": "2031-01-01T00:00:00Z"})
    assert "outside IGRF-14's validity" in log, log


def test_nan_input_discards_the_step_names_the_input_and_keeps_the_state(fmu_dir):
    with FmuInstance(fmu_dir / "AttitudeTruth.fmu", "truth") as fmu:
        fmu.set({"B_N[1]": 1e-5})
        fmu.initialize(0.0, 10.0)
        fmu.step(0.0, 1.0)
        before = fmu.get(["sigma_BN[1]", "sigma_BN[2]", "sigma_BN[3]"])
        fmu.set({"B_N[1]": float("nan")})
        with pytest.raises(FmuDiscard) as info:
            fmu.step(1.0, 1.0)
        assert "input B_N[1] is nan" in str(info.value) and "t=1 s" in str(info.value)
        assert info.value.instance == "truth" and info.value.time == 1.0
        assert fmu.get(["sigma_BN[1]", "sigma_BN[2]", "sigma_BN[3]"]) == before


def test_unsafe_fmu_archive_is_refused(tmp_path):
    bad = tmp_path / "evil.fmu"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("modelDescription.xml", "<x/>")
        z.writestr("../outside.txt", "no")
    with pytest.raises(UnsafeArchiveError, match="outside"):
        safe_extract(bad, tmp_path / "target")
    assert not (tmp_path / "outside.txt").exists()


def test_non_spd_inertia_fails_initialisation(fmu_dir):
    log = _failing_run(fmu_dir / "AttitudeTruth.fmu", stop_time=2.0, step_size=1.0,
                       start_values={"I_B[1,2]": 0.01})
    assert "I_B is not symmetric" in log, log
