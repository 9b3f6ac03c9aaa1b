"""Run control: scenario fault tables applied by the master, and ``run --step-size``."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from cosim.runtime.master import run
from cosim.runtime.mcapread import read_log
from cosim.runtime.scenario import ScenarioError, load

SCENARIO = """name = "faulty"
epoch_utc = "2018-06-01T00:00:00Z"
step_size = 1.0
stop_time = 12.0
seed = 1
connections = ["orbit.B_N -> truth.B_N", "truth.omega_meas_B -> filter.omega_meas_B",
               "truth.B_meas_B -> filter.B_meas_B", "orbit.B_N -> filter.B_N",
               "truth.sigma_BN -> filter.sigma_BN_ref", "orbit.r_BN_N -> css.r_BN_N",
               "orbit.r_SN_N -> css.r_SN_N", "orbit.shadow -> css.shadow",
               "orbit.gmst -> css.gmst", "truth.sigma_BN -> css.sigma_BN"]
[instances.orbit]
fmu = "OrbitEnvironment"
[instances.truth]
fmu = "AttitudeTruth"
[instances.css]
fmu = "CssAlbedo"
parameters = { albedo_model = "none", noise_std = 0.0 }
[instances.filter]
fmu = "AttitudeFilter"
parameters = { sensors = "tam" }
"""


@pytest.fixture(autouse=True)
def fmu_cache(monkeypatch, tmp_path_factory):
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


def _scenario(tmp_path, faults=""):
    path = tmp_path / "faulty.toml"
    path.write_text(SCENARIO + faults)
    return path


@pytest.mark.parametrize("entry, words", [
    ('signal = "truth"\nstart = 1\nstop = 2\nkind = "nan"',
     'faults (item 2).signal must be the "instance.output"'),
    ('signal = "truth.x"\nstart = 3\nstop = 2\nkind = "nan"',
     "faults (item 2): stop = 2 s must be after start = 3 s"),
    ('signal = "truth.x"\nstart = 1\nstop = 2\nkind = "spike"',
     "faults (item 2).kind must be one of \"nan\", \"stuck\", \"offset\", not a string 'spike'"),
    ('signal = "truth.x"\nstart = 1\nstop = 2\nkind = "offset"',
     'faults (item 2): kind = "offset" needs value'),
    ('signal = "truth.x"\nstart = 1\nkind = "nan"', "faults (item 2) needs stop"),
    ('signal = "truth.x"\nstart = 1\nstop = 2\nkind = "nan"\nwhen = 1',
     "unknown key 'when' in [faults (item 2)]"),
    ('signal = "truth.x"\nstart = "1"\nstop = 2\nkind = "nan"',
     "faults (item 2).start must be the fault's start in seconds, >= 0, not a string '1'"),
    ('signal = "nobody.x"\nstart = 1\nstop = 2\nkind = "nan"',
     "faults (item 2).signal 'nobody.x' names instance 'nobody'"),
])
def test_a_bad_fault_entry_is_refused_at_load_naming_it(tmp_path, entry, words):
    """The [[faults]] tables go through the scenario's validation (cosim.runtime.validate)."""
    path = _scenario(tmp_path, '\n[[faults]]\nsignal = "orbit.B_N"\nstart = 0\nstop = 1\n'
                     'kind = "nan"\n[[faults]]\n' + entry + "\n")
    with pytest.raises(ScenarioError) as info:
        load(path)
    assert words in str(info.value), str(info.value)


def test_the_master_applies_each_kind_to_what_the_readers_receive(tmp_path):
    """nan on the gyro (read by the filter), stuck and offset on the attitude (read by the CSS,
    whose sun vector in B shows the attitude it received): the readers get the faulted values,
    the sources' logs keep the true ones."""
    from fmus.common.attitude import mrp_to_dcm
    faults = """
[[faults]]
signal = "truth.omega_meas_B"
start = 3.0
stop = 5.0
kind = "nan"
[[faults]]
signal = "truth.sigma_BN"
start = 6.0
stop = 9.0
kind = "stuck"
[[faults]]
signal = "truth.sigma_BN[2]"
start = 10.0
stop = 11.0
kind = "offset"
value = 0.01
"""
    sc = load(_scenario(tmp_path, faults))
    out = tmp_path / "run.mcap"
    run(sc, out, say=lambda line: None)
    log = read_log(out)
    truth, flt, orbit = log.instance("truth"), log.instance("filter"), log.instance("orbit")
    css = log.instance("css")
    assert np.all(np.isfinite(truth["omega_meas_B"]))           # the source's own log: true
    # the gyro samples of t = 3 and 4 s (the truth steps before the filter) were lost, counted
    assert flt["skipped"][2] == 0.0 and flt["skipped"][3] == 1.0 and flt["skipped"][4] == 2.0
    assert flt["skipped"][5] == 2.0

    def sun_B(k, sigma):
        to_sun = orbit["r_SN_N"][k] - orbit["r_BN_N"][k]
        return mrp_to_dcm(sigma) @ (to_sun / np.linalg.norm(to_sun))
    for k in (5, 9, 11):                                       # outside the windows: the truth
        assert np.allclose(css["sHat_B"][k], sun_B(k, truth["sigma_BN"][k]), atol=1e-12), k
    for k in (6, 7, 8):                                        # stuck at the attitude of 5 s
        assert np.allclose(css["sHat_B"][k], sun_B(k, truth["sigma_BN"][5]), atol=1e-12), k
    shifted = truth["sigma_BN"][10] + [0.0, 0.01, 0.0]
    assert np.allclose(css["sHat_B"][10], sun_B(10, shifted), atol=1e-12)
    meta = log.metadata["albedo-cosim"]
    recorded = json.loads(meta["faults"])
    assert [f["kind"] for f in recorded] == ["nan", "stuck", "offset"]
    assert recorded[0]["readers"] == ["filter"] and recorded[1]["readers"] == ["css", "filter"]


def test_a_fault_on_an_unknown_output_is_refused_and_one_nobody_reads_is_noted(tmp_path):
    sc = load(_scenario(tmp_path, '\n[[faults]]\nsignal = "truth.omega"\nstart = 1.0\nstop = 2.0'
                                  '\nkind = "nan"\n'))
    with pytest.raises(ScenarioError, match="faults \\(item 1\\).signal = 'truth.omega': instance "
                       "'truth' has no output 'omega'"):
        run(sc, tmp_path / "a.mcap", say=lambda line: None)
    assert not (tmp_path / "a.mcap").exists()
    sc = load(_scenario(tmp_path, '\n[[faults]]\nsignal = "truth.q_BN"\nstart = 1.0\nstop = 2.0'
                                  '\nkind = "nan"\n'))
    notes = []
    run(sc, tmp_path / "b.mcap", say=notes.append)
    assert any("fault on truth.q_BN: no input reads this output" in n for n in notes), notes


def test_step_size_is_checked_and_replaces_the_scenarios(tmp_path):
    with pytest.raises(ScenarioError, match="--step-size 0.7: stop time 12 s is not a whole number "
                       "of steps of 0.7 s"):
        load(_scenario(tmp_path), step_size=0.7)
    with pytest.raises(ScenarioError, match="--step-size 0.0: step_size must be"):
        load(_scenario(tmp_path), step_size=0.0)
    assert load(_scenario(tmp_path), step_size=0.5).steps == 24


def test_the_cli_runs_at_another_step_size_and_refuses_a_bad_one_with_exit_2(tmp_path):
    path = _scenario(tmp_path)
    env = dict(os.environ)
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--out",
                           str(tmp_path / "half.mcap"), "--step-size", "0.5"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "24 steps of 0.5 s" in done.stdout
    assert read_log(tmp_path / "half.mcap").instance("truth")["time"][-1] == 12.0
    bad = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--out",
                          str(tmp_path / "bad.mcap"), "--step-size", "0.7"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "--step-size 0.7" in bad.stderr and not (tmp_path / "bad.mcap").exists()
