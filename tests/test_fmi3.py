"""FMI 3.0 FMUs beside the FMI 2.0 ones: the same models with arrays, validated, simulated alone by
FMPy, run by the master with the same MCAP log, refusing arrays of the wrong length."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from conftest import ALBEDO_DATA
from cosim.runtime.fmi import FmuError, open_instance
from cosim.runtime.fmi3 import element_view

MODELS = ["OrbitEnvironment", "AttitudeTruth", "CssAlbedo", "ArAlbedoEstimator", "AttitudeFilter"]
SCENARIOS = ["demo", "paper-albedo", "paper-attitude-ar", "paper-attitude-model4"]
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validation_and_the_fmi3_schema_report_no_problem(fmu3_dir, model):
    from lxml import etree
    import fmpy
    import zipfile

    path = str(fmu3_dir / f"{model}.fmu")
    assert validate_fmu(path) == []
    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "schema" / "fmi3"
                                      / "fmi3ModelDescription.xsd"))
    with zipfile.ZipFile(path) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    assert schema.validate(root), [str(e) for e in schema.error_log]
    md = read_model_description(path)
    assert md.fmiVersion == "3.0"
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    floats = [v for v in md.modelVariables if v.type == "Float64"]
    assert all(v.unit for v in floats), [v.name for v in floats if not v.unit]
    assert {v.unit for v in floats} <= {u.name for u in md.unitDefinitions}
    assert [v.name for v in md.modelVariables if v.causality == "independent"] == ["time"]


@pytest.mark.parametrize("model", MODELS)
def test_the_same_variables_as_fmi2_with_vectors_as_arrays(fmu_dir, fmu3_dir, model):
    """Element by element, the FMI 3.0 FMU has the FMI 2.0 FMU's variables (names, causality,
    start values, units); and a vector is one array variable with its dimensions."""
    md2 = read_model_description(str(fmu_dir / f"{model}.fmu"))
    md3 = read_model_description(str(fmu3_dir / f"{model}.fmu"))
    view = {e.name: e for e in element_view(md3).modelVariables if e.causality != "independent"}
    fmi2 = {v.name: v for v in md2.modelVariables}
    assert list(view) == list(fmi2)
    for name, v in fmi2.items():
        e = view[name]
        assert (e.causality, e.unit or None) == (v.causality, v.unit or None), name
        if v.start is not None and v.type == "Real":
            assert float(e.start) == float(v.start), (name, e.start, v.start)
    arrays = {v.name: [d.start for d in v.dimensions] for v in md3.modelVariables if v.dimensions}
    assert len(arrays) < len([v for v in md2.modelVariables if v.name.endswith("]")])
    if model == "CssAlbedo":
        assert arrays["I"] == [24] and arrays["r_BN_N"] == [3]
    if model == "AttitudeTruth":
        assert arrays["I_B"] == [3, 3]


# each FMU on its own, with its arrays set as arrays
STARTS = {
    "OrbitEnvironment": {"alt_km": 700.0},
    "AttitudeTruth": {"B_N": [2e-5, -1e-5, 3e-5], "sigma_BN_0": [0.1, 0.2, -0.1], "seed": 4,
                      "I_B": [[0.06, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.02]]},
    "CssAlbedo": {"r_BN_N": [6.0e6, 3.0e6, 2.0e6], "r_SN_N": [1.4e11, 5e10, 0.0],
                  "sigma_BN": [0.2, 0.0, 0.1], "albedo_model": "constant", "seed": 3},
    "ArAlbedoEstimator": {"y_css_B": [1.2, 0.4, 0.0], "sigma_BN": [0.0, 0.0, 0.1]},
    "AttitudeFilter": {"omega_meas_B": [0.05, -0.03, 0.0], "B_meas_B": [2e-5, 0.0, 0.0],
                       "B_N": [0.0, 2e-5, 0.0], "sigma_BN_ref": [0.1, 0.0, 0.0], "seed": 2},
}
READ = {"OrbitEnvironment": ["r_BN_N", "sHat_N"], "AttitudeTruth": ["sigma_BN", "B_meas_B"],
        "CssAlbedo": ["I", "albedo_B"], "ArAlbedoEstimator": ["I_albedo_est", "albedo_meas_B"],
        "AttitudeFilter": ["sigma_BN_est", "P_sigma_diag"]}


def _flat3(starts):
    """FMPy's form of ``starts`` for FMI 3.0: a matrix as its values in row-major order."""
    return {name: [x for row in value for x in row]
            if isinstance(value, list) and isinstance(value[0], list) else value
            for name, value in starts.items()}


def _flat2(starts):
    """The FMI 2.0 names of ``starts``' arrays: r_BN_N -> r_BN_N[1] ..., I_B -> I_B[i,j]."""
    out = {}
    for name, value in starts.items():
        if isinstance(value, list) and isinstance(value[0], list):
            out.update({f"{name}[{i + 1},{j + 1}]": x for i, row in enumerate(value)
                        for j, x in enumerate(row)})
        elif isinstance(value, list):
            out.update({f"{name}[{i + 1}]": x for i, x in enumerate(value)})
        else:
            out[name] = value
    return out


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_simulates_each_fmi3_fmu_alone_with_arrays_and_gets_the_fmi2_numbers(
        fmu_dir, fmu3_dir, model):
    """fmpy.simulate_fmu sets the arrays as arrays and returns them as (steps, n) columns; the
    same seeds give the FMI 2.0 FMU's numbers, to the bit."""
    starts, names = STARTS[model], READ[model]
    result3 = simulate_fmu(str(fmu3_dir / f"{model}.fmu"), stop_time=5.0, output_interval=1.0,
                           start_values=_flat3(starts), output=names)
    out2 = [f"{n}[{i + 1}]" for n in names for i in range(np.shape(result3[n])[1])]
    result2 = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=5.0, output_interval=1.0,
                           start_values=_flat2(starts), output=out2)
    for n in names:
        arr = np.asarray(result3[n])
        assert arr.ndim == 2 and arr.shape[0] == 6, (n, arr.shape)
        fmi2 = np.column_stack([result2[f"{n}[{i + 1}]"] for i in range(arr.shape[1])])
        assert np.array_equal(arr, fmi2), (n, arr[-1], fmi2[-1])
        assert np.all(np.isfinite(arr))


@pytest.mark.parametrize("values", [[7.0e6, 0.0], [7.0e6, 0.0, 0.0, 1.0]])
def test_an_array_of_the_wrong_length_is_refused_with_both_lengths(fmu3_dir, values):
    """fmi3SetFloat64 with too few or too many values for r_BN_N (3). pythonfmu3 turns any
    exception of the slave into fmi3Fatal and drops the Python instance, so the instance is
    finished (and closed without another FMI call)."""
    with open_instance(fmu3_dir / "CssAlbedo.fmu", "css") as fmu:
        vr = fmu.variables["r_BN_N[1]"].valueReference
        with pytest.raises(FmuError) as info:
            fmu._call("fmi3SetFloat64", fmu._fmu.setFloat64, [vr], values)
        assert f"r_BN_N (3) needs 3 values, {len(values)} were given" in " ".join(
            info.value.log), info.value.log
        assert info.value.status == "fatal" and fmu.state == "fatal"


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_a_scenario_value_of_the_wrong_length_is_refused_with_both_lengths(fmi_version):
    from cosim.runtime.master import run
    from cosim.runtime.scenario import ScenarioError, apply_overrides, load

    sc = apply_overrides(load("demo", stop_time=2.0), ["truth.sigma_BN_0=[0.1, 0.2]"])
    with pytest.raises(ScenarioError, match=r"sigma_BN_0 has 3 elements; the value given has 2"):
        run(sc, None, say=lambda line: None, fmi_version=fmi_version)
    sc = apply_overrides(load("demo", stop_time=2.0), ["truth.I_B=[[1.0, 0.0], [0.0, 1.0]]"])
    with pytest.raises(ScenarioError, match=r"I_B has 3 x 3 elements; the value given has 2 x 2"):
        run(sc, None, say=lambda line: None, fmi_version=fmi_version)


def _messages(log):
    # /timing: the wall clock's, not the models'
    return {t: (d.schema, d.log_times, d.messages) for t, d in log.topics.items() if t != "/timing"}


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_builtin_scenario_logs_the_same_messages_with_fmi3(scenario):
    """200 s of each built-in scenario with --fmi-version 3: the same topics, schemas, times and
    values as with FMI 2.0, bit for bit (measured: identical in all four); the metadata says which
    version ran."""
    from cosim import run_scenario

    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    logs = {v: run_scenario(scenario, stop_time=200.0, fmi_version=v) for v in (2, 3)}
    assert _messages(logs[3]) == _messages(logs[2])
    assert sum(len(d.messages) for d in logs[3].topics.values()) > 200
    for v, log in logs.items():
        versions = json.loads(log.metadata["albedo-cosim"]["fmi_versions"])
        assert set(versions.values()) == {f"{v}.0"}, versions


def test_the_cli_builds_and_runs_fmi3(tmp_path):
    env = {**os.environ, "ALBEDO_COSIM_FMU_CACHE": str(tmp_path / "cache")}
    env.pop("ALBEDO_COSIM_DATA", None)
    cli = [sys.executable, "-m", "cosim.cli"]
    built = subprocess.run(cli + ["build", "--fmi-version", "3", "--out", str(tmp_path / "b")],
                           capture_output=True, text=True, env=env, cwd=ROOT)
    assert built.returncode == 0, built.stderr
    assert "5 FMI 3.0 FMUs" in built.stdout, built.stdout
    assert read_model_description(str(tmp_path / "b" / "CssAlbedo.fmu")).fmiVersion == "3.0"
    ran = subprocess.run(cli + ["run", "demo", "--stop-time", "5", "--fmi-version", "3", "--out",
                                str(tmp_path / "d.mcap")], capture_output=True, text=True,
                         env=env, cwd=ROOT)
    assert ran.returncode == 0, ran.stderr
    assert "demo: 5 steps" in ran.stdout, ran.stdout
    refused = subprocess.run(cli + ["build", "--fmi-version", "4"], capture_output=True,
                             text=True, env=env, cwd=ROOT)
    assert refused.returncode == 2 and "invalid choice: 4" in refused.stderr, refused.stderr
