"""SSP export, run by libcosim and by FMPy's simulate_ssp, against our master in Jacobi stepping."""

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from cosim.runtime.master import run
from cosim.runtime.mcapread import read_log
from cosim.runtime.scenario import ScenarioError, load
from cosim.runtime.ssp import export_ssp

libcosim = pytest.importorskip("libcosimpy.CosimExecution")


@pytest.fixture(autouse=True)
def fmu_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


def _master_jacobi(scenario, path):
    run(scenario, path, say=lambda line: None, stepping="jacobi")
    return read_log(path)


def test_the_exported_ssp_runs_in_libcosim_and_matches_our_master(tmp_path):
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    scenario = load("demo", stop_time=20.0)
    ssp = tmp_path / "demo.ssp"
    notes = export_ssp(scenario, ssp, say=lambda line: None)
    assert any("not exported: [log] tf" in n for n in notes)
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
    assert "SystemStructure.ssd" in names and "resources/CssAlbedo.fmu" in names
    execution = libcosim.CosimExecution.from_ssp_file(str(ssp), step_size=10**9)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    execution.simulate_until(20 * 10**9)
    log = _master_jacobi(load("demo", stop_time=20.0), tmp_path / "jacobi.mcap")
    checks = {"orbit": ["r_BN_N", "B_N"], "truth": ["sigma_BN", "omega_meas_B", "B_meas_B"],
              "css": ["sHat_B", "I_albedo"], "model4": ["I"]}
    for instance, fields in checks.items():
        index = execution.slave_index_from_instance_name(instance)
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        ours = log.instance(instance)
        for field in fields:
            names = sorted((n for n in refs if n.split("[")[0] == field),
                           key=lambda n: int(n[n.index("[") + 1:-1]))
            theirs = observer.last_real_values(index, [refs[n] for n in names])
            assert np.allclose(theirs, ours[field][-1], rtol=1e-12, atol=1e-15), (instance, field)


def test_fmpy_simulate_ssp_runs_an_export_and_matches_after_its_zero_start(tmp_path):
    from fmpy.ssp.simulation import simulate_ssp

    body = """
name = "orbit-truth"
stop_time = 30.0
connections = ["orbit.B_N -> truth.B_N"]
[instances.orbit]
fmu = "OrbitEnvironment"
[instances.truth]
fmu = "AttitudeTruth"
parameters = { seed = 0 }
"""
    path = tmp_path / "orbit_truth.toml"
    path.write_text(body)
    ssp = tmp_path / "orbit_truth.ssp"
    export_ssp(load(path), ssp, say=lambda line: None)
    result = simulate_ssp(str(ssp), stop_time=30.0, step_size=1.0)
    log = _master_jacobi(load(path), tmp_path / "jacobi.mcap")
    orbit, truth = log.instance("orbit"), log.instance("truth")
    # FMPy labels the values after the step from t to t + h with t (row k holds t_{k+1}), and
    # starts every connector at 0.0 (its first magnetometer sample sees no field)
    for k in range(0, 29):
        for end in ("orbit", "truth"):
            got = [result[f"{end}.B_N[{i}]"][k] for i in (1, 2, 3)]
            assert np.allclose(got, orbit["B_N"][k + 1], rtol=1e-12), (end, k)
    assert len(result) == 30 and np.all(np.isfinite(truth["sigma_BN"]))


def test_export_refuses_unknown_names_and_the_cli_writes_the_archive(tmp_path):
    scenario = load("demo", stop_time=5.0)
    scenario.connections[0].source_var = "B_NN"
    with pytest.raises(ScenarioError, match="did you mean 'B_N'"):
        export_ssp(scenario, tmp_path / "x.ssp", say=lambda line: None)
    assert not (tmp_path / "x.ssp").exists()
    out = tmp_path / "cli.ssp"
    run_ = subprocess.run([sys.executable, "-m", "cosim.cli", "export-ssp", "demo", "--out",
                           str(out)], capture_output=True, text=True, timeout=300)
    assert run_.returncode == 0, run_.stderr
    assert "wrote" in run_.stdout and zipfile.is_zipfile(out)


RUN_SSP = """
import json, math, os, sys
ssp, host = sys.argv[1], sys.argv[2]
if host == "libcosim":
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(ssp, step_size=10**9)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    ok = execution.simulate_until(200 * 10**9)
    values, nan = [], set()
    slaves = {s.index: s.name.decode() if isinstance(s.name, bytes) else s.name
              for s in execution.slave_infos()}
    for index in range(execution.num_slaves()):
        outputs = [v for v in execution.slave_variables(index) if v.causality == 2]
        got = observer.last_real_values(index, [v.reference for v in outputs])
        values += got
        for v, x in zip(outputs, got):
            name = v.name.decode() if isinstance(v.name, bytes) else v.name
            if not math.isfinite(x):
                nan.add(slaves[index] + "." + name.split("[")[0])
    # an ArAlbedoEstimator on the summed vector does not estimate the per-photodiode albedo: its
    # I_albedo_est, I_albedo_var, I_albedo_pred and its variance are NaN by declaration
    # (docs/models.md)
    vector = {n for n in nan if n.split(".")[1] in ("I_albedo_est", "I_albedo_var",
                                                    "I_albedo_pred", "I_albedo_pred_var")}
    print(json.dumps({"ok": bool(ok), "finite": not (nan - vector), "n": len(values),
                      "nan": sorted(nan)}))
else:
    from fmpy.ssp.simulation import simulate_ssp
    result = simulate_ssp(ssp, stop_time=200.0, step_size=1.0)
    rows = [list(row)[1:] for row in result]
    print(json.dumps({"ok": len(result) == 200, "n": len(rows[-1]),
                      "finite": all(math.isfinite(v) for row in rows for v in row)}))
"""


@pytest.mark.parametrize("host", ["libcosim", "fmpy"])
@pytest.mark.parametrize("name", ["demo", "paper-albedo", "paper-attitude-ar",
                                  "paper-attitude-model4"])
def test_every_builtin_scenario_runs_200_s_as_ssp_in_another_host(name, host, tmp_path):
    """Each host in its own process: an FMU that reported fatal would abort libcosim's process.
    The FMUs start from whatever the host gives them (libcosim and FMPy hand zeros to inputs
    whose sources have not stepped yet) and stay finite."""
    ssp = tmp_path / f"{name}.ssp"
    export_ssp(load(name, stop_time=200.0), ssp, say=lambda line: None)
    done = subprocess.run([sys.executable, "-c", RUN_SSP, str(ssp), host], capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["ok"] and result["finite"] and result["n"] > 0, result
    vector_ars = {n for n, spec in load(name).instances.items()
                  if spec.fmu == "ArAlbedoEstimator" and spec.parameters.get("measurement")
                  == "vector"}
    assert {n.split(".")[0] for n in result.get("nan", [])} <= vector_ars, result
