"""The system FMU (``albedo-cosim export-fmu``): a whole scenario as one FMI 2.0 FMU.

Exported from paper-attitude-ar with the CERES map at hand (so the map is bundled), then run
- by the FMI Compliance Checker in an empty environment (no Python in the host, no data folder):
  every output at every step equals the log of ``albedo-cosim run`` with the same settings;
- in FMPy: the same, and an input the scenario leaves unconnected (``truth.torque_B``) acts as
  ``--set truth.torque_B=...`` does in a run; a step that is not a whole number of the scenario's
  steps is refused.
"""

import csv
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ALBEDO_DATA, SHARED
from cosim.runtime.mcapread import read_log

CHECKER = SHARED / "tools" / "fmi-compliance-checker" / "fmuCheck.linux64"
STOP = 200


def cli(*args, env=None, cwd=None):
    done = subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=900)
    return done.returncode, done.stdout, done.stderr


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """(system FMU, the run's log, its torque variant's log) of paper-attitude-ar, 200 s."""
    if not ALBEDO_DATA.is_dir():
        pytest.fail(f"the CERES maps are needed at {ALBEDO_DATA}")
    folder = tmp_path_factory.mktemp("system")
    env = {**os.environ, "ALBEDO_COSIM_DATA": str(ALBEDO_DATA)}
    fmu, log, torqued = folder / "system.fmu", folder / "run.mcap", folder / "torque.mcap"
    status, out, err = cli("export-fmu", "paper-attitude-ar", "--out", str(fmu), "--stop-time",
                           str(STOP), env=env)
    assert status == 0, err
    assert "css: albedo map Earth_ALB_2018_CERES_Clear_1x1.csv bundled" in err, err
    for path, extra in ((log, []), (torqued, ["--set", "truth.torque_B=[2e-5, -1e-5, 0.0]"])):
        status, _, err = cli("run", "paper-attitude-ar", "--out", str(path), "--stop-time",
                             str(STOP), *extra, env=env)
        assert status == 0, err
    return fmu, read_log(log), read_log(torqued)


def run_values(log, names, row=-1):
    """The logged values of ``instance.variable[i]`` (or ``[i,j]``, of a k x 3 matrix) names at
    message ``row``."""
    out = []
    for name in names:
        instance, variable = name.split(".", 1)
        base, _, index = variable.partition("[")
        value = log.instance(instance)[base][row]
        if "," in index:                                  # a matrix element name[i,j]
            i, j = (int(x) for x in index[:-1].split(","))
            value = np.asarray(value).reshape(-1, 3)[i - 1, j - 1]
        elif index:
            value = value[int(index[:-1]) - 1]
        out.append(float(value))
    return np.array(out)


def test_the_checker_runs_it_without_python_or_data_and_gets_the_runs_numbers(exported,
                                                                               tmp_path):
    fmu, log, _ = exported
    table, check_log = tmp_path / "out.csv", tmp_path / "check.log"
    done = subprocess.run([str(CHECKER), "-k", "cs", "-s", str(STOP), "-h", "1", "-n", "0",
                           "-l", "3", "-t", str(tmp_path), "-o", str(table), "-e", str(check_log),
                           str(fmu)], env={"PATH": "/usr/bin:/bin"}, cwd=tmp_path,
                          capture_output=True, timeout=900)
    text = check_log.read_text()
    assert done.returncode == 0 and "Checker reported:\n\t0 Warning(s)\n\t0 Error(s)" in text, \
        text[-3000:]
    rows = list(csv.reader(table.open()))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    assert values.shape[0] == STOP + 1 and values[-1, 0] == STOP
    assert np.isfinite(values).all()
    names = header[1:]
    # 174 outputs before the calibration ones (css: scale_true, bias_true, normals_true_B; filter:
    # css_scale_est, css_bias_est and their sigmas, css_normal_std, css_normals_est_B; ar:
    # I_albedo_var, I_albedo_pred and its variance): 174 + 24 * 10 + 72 * 2 = 558 (24 photodiodes;
    # 72 elements of each normals matrix)
    assert len(names) == 558 and "filter.sigma_BN_est[1]" in names and "css.I[24]" in names
    assert "css.normals_true_B[24,3]" in names and "filter.css_normals_est_B[1,1]" in names
    for row in (1, STOP // 2, STOP):
        expected = run_values(log, names, row)
        worst = np.max(np.abs(values[row, 1:] - expected) / np.maximum(1.0, np.abs(expected)))
        assert worst <= 1e-12, f"t = {row} s: largest relative difference {worst:.3g}"


def in_fresh_python(code, *args):
    """Run ``code`` in a new Python process (argv[1:] = ``args``) and return what it printed as
    JSON. The system FMU is hosted by FMPy in a process of its own here: hosted in the test
    process, after other test files' FMUs, it crashed twice in about ten suite runs inside
    exitInitializationMode (docs/other-tools.md)."""
    import json

    done = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


SIMULATE = """
import json, sys
from fmpy import simulate_fmu
fmu, stop, step, inputs, names = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), \
    json.loads(sys.argv[4]), json.loads(sys.argv[5])
result = simulate_fmu(fmu, stop_time=stop, step_size=step, output_interval=step, output=names,
                      start_values=inputs)
print(json.dumps({n: float(result[n][-1]) for n in names}))
"""


def simulate(fmu, inputs=None, step=1.0, stop=STOP):
    """({name: last value}, names) of FMPy's simulate_fmu of ``fmu``, in a fresh process."""
    import json

    names = [f"filter.sigma_BN_est[{i}]" for i in (1, 2, 3)] + ["truth.omega_BN_B[1]"]
    return in_fresh_python(SIMULATE, fmu, stop, step, json.dumps(inputs or {}),
                           json.dumps(names)), names


def test_fmpy_gets_the_filter_estimate_of_the_run(exported):
    fmu, log, _ = exported
    result, names = simulate(fmu)
    got = np.array([result[n] for n in names])
    assert np.max(np.abs(got - run_values(log, names))) <= 1e-9, (got, run_values(log, names))


def test_an_unconnected_input_acts_as_a_set_value_does_in_a_run(exported):
    fmu, log, torqued = exported
    torque = {"truth.torque_B[1]": 2e-5, "truth.torque_B[2]": -1e-5}
    result, names = simulate(fmu, torque)
    got = np.array([result[n] for n in names])
    assert np.max(np.abs(got - run_values(torqued, names))) <= 1e-9
    assert np.max(np.abs(got - run_values(log, names))) > 1e-4      # the torque mattered


STEPPER = """
import json, sys
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from cosim.runtime.fmi import safe_extract

fmu, folder = sys.argv[1], sys.argv[2]
md = read_model_description(fmu)
refs = {v.name: v.valueReference for v in md.modelVariables}
safe_extract(fmu, folder)
slave = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="system")
slave.instantiate(loggingOn=True, callbacks=None)
try:
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    try:
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.5)
        half = "accepted"
    except FMICallException as exc:
        half = str(exc)
    for k in range(5):
        slave.doStep(currentCommunicationPoint=2.0 * k, communicationStepSize=2.0)
    got = slave.getReal([refs["filter.sigma_BN_est[1]"]])[0]
    slave.terminate()
finally:
    slave.freeInstance()
print(json.dumps({"half": half, "got": got}))
"""


def test_a_step_that_is_not_whole_scenario_steps_is_refused(exported, tmp_path):
    """Half a scenario step is discarded with the reason in the log; two steps at once are
    two of the master's steps."""
    fmu, log, _ = exported
    done = in_fresh_python(STEPPER, fmu, tmp_path / "x")
    assert "status 2" in done["half"], done                    # fmi2Discard
    assert done["got"] == run_values(log, ["filter.sigma_BN_est[1]"], row=10)[0]


def test_export_refuses_what_it_cannot_write(tmp_path):
    status, _, err = cli("export-fmu", "demo", "--out", str(tmp_path / "x.zip"))
    assert status == 2 and "must end in .fmu" in err
    existing = tmp_path / "there.fmu"
    existing.write_bytes(b"keep")
    status, _, err = cli("export-fmu", "demo", "--out", str(existing))
    assert status == 2 and "exists" in err and existing.read_bytes() == b"keep"
    status, _, err = cli("export-fmu", "demo", "--out", str(tmp_path / "y.fmu"), "--set",
                         "nosuch.param=1")
    assert status == 2 and "no instance 'nosuch'" in err, err
    assert not (tmp_path / "y.fmu").exists()


def test_a_scenario_that_fell_back_to_the_embedded_map_exports_and_runs(tmp_path):
    """Without the map at hand, paper-attitude-ar runs on the embedded map (it allows that, with a
    note); its system FMU then initialises and runs too, and says so in its own log."""
    empty = tmp_path / "no-maps"
    empty.mkdir()
    env = {**os.environ, "ALBEDO_COSIM_DATA": str(empty), "XDG_DATA_HOME": str(empty)}
    fmu = tmp_path / "embedded.fmu"
    status, _, err = cli("export-fmu", "paper-attitude-ar", "--out", str(fmu), "--stop-time", "5",
                         env=env)
    assert status == 0 and "is not at hand" in err, err
    result, names = simulate(fmu, stop=5.0)
    assert np.all(np.isfinite([result[n] for n in names]))
