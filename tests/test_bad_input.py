"""Mistakes and accidents at the command line (issue 21), class by class, through the CLI: bad
input exits 2 with one line naming the input and nothing written or changed; a run that is
stopped exits 130 / 143 with a complete log; nothing is lost, nothing is silently wrong.

Most commands run in-process through ``cosim.cli.run_cli`` (the CLI's exit status, without
leaving the process); the ones about processes (signals, locks, a plain FMPy host) run as
subprocesses.
"""

import contextlib
import io
import json
import math
import os
import signal
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import wait_for_size
from cosim.cli import make_parser, run_cli
from cosim.runtime.mcapread import read_log
from fmus.common.attitude import mrp_angle, mrp_relative

ROOT = Path(__file__).resolve().parents[1]
DEMO = (ROOT / "cosim" / "scenarios" / "demo.toml").read_text()
TLE1 = "1 25544U 98067A   18152.50000000  .00001635  00000-0  32255-4 0  9998"   # 2018-06-01 12 h
TLE2 = "2 25544  51.6401 106.5447 0003822 180.3325 283.5367 15.54008439116172"


@pytest.fixture(autouse=True)
def fmu_cache(tmp_path_factory, monkeypatch, built):
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The project's five FMUs in the session's cache, built once, in a process of their own."""
    cache = str(tmp_path_factory.getbasetemp() / "fmu_cache")
    code = ("import os, sys\nfrom cosim.runtime.build import SLAVES\n"
            "from cosim.runtime.fmucache import project_fmu\n"
            "for model in SLAVES:\n    project_fmu(model)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=dict(os.environ, ALBEDO_COSIM_FMU_CACHE=cache), timeout=600)
    assert done.returncode == 0, done.stderr


def cli(*args, env=None):
    """Run the CLI in this process: (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    saved = dict(os.environ)
    os.environ.update(env or {})
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                status = run_cli([str(a) for a in args])
            except SystemExit as exc:           # argparse
                status = exc.code
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return status, out.getvalue(), err.getvalue()


def cli_process(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *map(str, args)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def refused(done, *words):
    """Exit 2, no traceback, one line on stderr, holding ``words``."""
    status, _, err = done
    assert status == 2, (status, err)
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line]
    assert len(errors) == 1, err
    for word in words:
        assert word in errors[0], (word, errors[0])
    return errors[0]


def files(folder):
    return sorted(p.name for p in Path(folder).iterdir())


def scenario(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory, built):
    path = tmp_path_factory.mktemp("demo") / "demo.mcap"
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE",
                          str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    status, _, err = cli("run", "demo", "--out", path, "--stop-time", "200")
    assert status == 0, err
    return path


# --- 1. data lost ---------------------------------------------------------------------------
def test_a_second_run_on_the_same_out_is_refused_and_sigterm_keeps_the_old_file(demo_log,
                                                                                 tmp_path):
    """Two runs writing one --out: the second is refused while the first writes. SIGTERM (what
    timeout and batch systems send) stops a --force run like Ctrl-C: exit 143, the old file kept
    byte for byte, the new log complete beside it, nothing hidden left."""
    out = tmp_path / "same.mcap"
    out.write_bytes(demo_log.read_bytes())
    before = out.read_bytes()
    first = cli_process("run", "demo", "--out", out, "--force", "--stop-time", "100000")
    wait_for_size(tmp_path / "same.partial.mcap", 100_000, first)
    refused(cli("run", "demo", "--out", out, "--force", "--stop-time", "5"),
            "being written by another albedo-cosim command")
    first.send_signal(signal.SIGTERM)
    _, stderr = first.communicate(timeout=120)
    assert first.returncode == 143, stderr
    assert "interrupted (SIGTERM)" in stderr and "same.mcap is unchanged" in stderr, stderr
    assert out.read_bytes() == before
    assert files(tmp_path) == ["same.interrupted.mcap", "same.mcap"]
    log = read_log(tmp_path / "same.interrupted.mcap")
    end = log.metadata["albedo-cosim-end"]
    assert log.complete and end["status"] == "interrupted" and end["reason"] == "SIGTERM", end
    assert len(log.topics["/truth"].messages) == int(end["steps"]) + 1


def test_sighup_stops_a_run_with_a_complete_log_and_exit_143(tmp_path):
    out = tmp_path / "hup.mcap"
    proc = cli_process("run", "demo", "--out", out, "--stop-time", "100000")
    wait_for_size(tmp_path / "hup.partial.mcap", 100_000, proc)
    proc.send_signal(signal.SIGHUP)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 143, stderr
    log = read_log(out)
    assert log.complete and log.metadata["albedo-cosim-end"]["reason"] == "SIGHUP"
    assert files(tmp_path) == ["hup.mcap"]


def test_an_output_that_is_an_input_of_the_same_command_is_refused(tmp_path, demo_log):
    victim = scenario(tmp_path, DEMO, "victim.toml")
    refused(cli("run", victim, "--out", victim, "--force", "--stop-time", "3"),
            "--out", "victim.toml", "is also an input", "the scenario file")
    assert victim.read_text() == DEMO
    copy = tmp_path / "log.mcap"
    copy.write_bytes(demo_log.read_bytes())
    refused(cli("plot", copy, "--signal", "css.I[1]", "--out", copy, "--force"),
            "is also an input", "the log plotted")
    assert copy.read_bytes() == demo_log.read_bytes()
    assert files(tmp_path) == ["log.mcap", "victim.toml"]


@pytest.mark.parametrize("args, words", [
    (["--stop-time", "1e12"], ["--stop-time", "at most 100,000,000"]),
    (["--set", "css.noise_sdt=0.1"], ["--set css.noise_sdt=0.1", "noise_std"]),
    (["--set", "css.albedo_map_file=/no/such/map.csv"], ["/no/such/map.csv", "does not exist"]),
    (["--set", "truth.seed=99999999999"], ["truth.seed", "32 bits"]),
    (["--stop-time", "inf"], ["--stop-time", "finite"]),
    (["--set", 'orbit.epoch_utc="2100-01-01T00:00:00Z"'], ["orbit", "IGRF"]),    # at init
])
def test_a_refused_run_writes_nothing_so_the_retry_is_not_refused(tmp_path, demo_log, args,
                                                                  words):
    out = tmp_path / "run.mcap"
    refused(cli("run", "demo", "--out", out, *args), *words)
    assert files(tmp_path) == []
    old = tmp_path / "old.mcap"
    old.write_bytes(demo_log.read_bytes())
    refused(cli("run", "demo", "--out", old, "--force", *args), *words)
    assert old.read_bytes() == demo_log.read_bytes() and files(tmp_path) == ["old.mcap"]
    status, _, err = cli("run", "demo", "--out", out, "--stop-time", "2")
    assert status == 0, err


def test_a_montecarlo_with_a_bad_set_is_refused_before_its_folder_exists(tmp_path):
    campaign = tmp_path / "campaign"
    refused(cli("montecarlo", "demo", "--runs", "2", "--stop-time", "2", "--workers", "1",
                "--set", "css.noise_sdt=0.1", "--out", campaign),
            "--set css.noise_sdt=0.1", "did you mean 'noise_std'")
    assert not campaign.exists()
    status, out, err = cli("montecarlo", "demo", "--runs", "1", "--stop-time", "2", "--workers",
                           "1", "--set", "css.noise_std=0.1", "--out", campaign)
    assert status == 0 and "1 of 1 runs ok" in out, err
    refused(cli("montecarlo", "demo", "--runs", "1", "--stop-time", "2", "--workers", "1",
                "--out", campaign), "holds another campaign", "--force")


def test_an_out_that_is_a_folder_is_refused_and_nothing_is_written_beside_it(tmp_path):
    folder = tmp_path / "results"
    folder.mkdir()
    refused(cli("run", "demo", "--out", folder, "--force", "--stop-time", "2"), "is a folder")
    refused(cli("export-ssp", "demo", "--out", folder, "--force"), "is a folder")
    assert files(tmp_path) == ["results"] and files(folder) == []


# --- 2. silently wrong physics ----------------------------------------------------------------
def test_a_fast_spin_turns_the_attitude_instead_of_collapsing_it(tmp_path):
    out = tmp_path / "spin.mcap"
    status, _, err = cli("run", "demo", "--out", out, "--stop-time", "3", "--set",
                         "truth.omega_BN_B_0=[100,0,0]", "--set", "truth.random_attitude_0=false")
    assert status == 0, err
    truth = read_log(out).instance("truth")
    turn = (100.0 + math.pi) % (2 * math.pi) - math.pi       # 100 rad a second about x
    for k in range(3):
        angle = mrp_angle(mrp_relative(truth["sigma_BN"][k + 1], truth["sigma_BN"][k]))
        assert abs(angle - abs(turn)) < 1e-6, (k, angle, turn)
    assert np.allclose(truth["omega_BN_B"][-1], [100.0, 0.0, 0.0])


def test_an_epoch_set_on_the_orbit_is_the_runs_epoch_and_two_epochs_are_refused(tmp_path):
    out = tmp_path / "epoch.mcap"
    status, _, err = cli("run", "demo", "--out", out, "--stop-time", "2", "--set",
                         'orbit.epoch_utc="2019-01-01T00:00:00Z"')
    assert status == 0 and "the run's epoch is 2019-01-01T00:00:00Z" in err, err
    log = read_log(out)
    assert log.topics["/orbit"].log_times[0] == 1546300800 * 10**9
    assert log.metadata["albedo-cosim"]["epoch_utc"] == "2019-01-01T00:00:00Z"
    text = DEMO.replace('fmu = "OrbitEnvironment"',
                        'fmu = "OrbitEnvironment"\nparameters = { epoch_utc = "2019-01-01T00:00:00Z" }')
    refused(cli("run", scenario(tmp_path, text), "--out", tmp_path / "two.mcap"),
            "instances.orbit.parameters.epoch_utc", "a run has one epoch")
    shared = DEMO.replace("[instances.orbit]", '[shared]\ne = { value = "2019-01-01T00:00:00Z", '
                          'to = ["orbit.epoch_utc"] }\n\n[instances.orbit]')
    refused(cli("run", scenario(tmp_path, shared, "shared.toml"), "--out", tmp_path / "two.mcap"),
            "shared.e targets 'orbit.epoch_utc'", "a run has one epoch")


def test_a_tle_far_from_the_run_is_refused_with_the_limit_named(tmp_path):
    body = (f'stop_time = 2.0\nepoch_utc = "EPOCH"\n[instances.orbit]\nfmu = "OrbitEnvironment"\n'
            f'[instances.orbit.parameters]\ntle_line1 = "{TLE1}"\ntle_line2 = "{TLE2}"\n')
    old = scenario(tmp_path, body.replace("EPOCH", "2022-06-01T00:00:00Z"))
    refused(cli("run", old, "--out", tmp_path / "o.mcap"), "instances.orbit.parameters.tle_line1",
            "1460.5 days", "tle_max_age_days = 30")
    status, _, err = cli("run", old, "--out", tmp_path / "o.mcap", "--set",
                         "orbit.tle_max_age_days=2000")
    assert status == 0, err
    near = scenario(tmp_path, body.replace("EPOCH", "2018-06-03T00:00:00Z"), "near.toml")
    status, _, err = cli("run", near, "--out", tmp_path / "n.mcap")
    assert status == 0, err


@pytest.mark.parametrize("head, words", [
    ("step_size = 1e-300\n", ["step_size", "whole number of nanoseconds", "1e-300"]),
    ("step_size = 1e-3\nstop_time = 1e6\n", ["1e+09 steps", "at most 100,000,000"]),
    ("step_size = 0.0\n", ["step_size", "> 0"]),
    ("stop_time = 2.5\n", ["not a whole number of steps"]),
])
def test_a_step_size_that_never_ends_is_refused(tmp_path, head, words):
    text = head + DEMO.replace("step_size = 1.0\n", "").replace("stop_time = 600.0\n", "")
    refused(cli("run", scenario(tmp_path, text), "--out", tmp_path / "o.mcap"), *words)


def test_the_step_size_option_is_checked_like_step_size():
    from cosim.runtime.scenario import ScenarioError, load
    with pytest.raises(ScenarioError, match=r"--step-size 1e-300: step_size must be"):
        load("demo", step_size=1e-300)
    with pytest.raises(ScenarioError, match="not a whole number of steps of 7 s"):
        load("demo", step_size=7.0)
    assert load("demo", step_size=0.5).steps == 1200


# --- 3. silently not what was asked --------------------------------------------------------------
TWO = '[instances.orbit]\nfmu = "OrbitEnvironment"\n[instances.truth]\nfmu = "AttitudeTruth"\n'


@pytest.mark.parametrize("connection, words", [
    ("orbit.r_BN_N -> truth.B_N", ["orbit.r_BN_N is in [m]", "truth.B_N in [T]"]),
    ("orbit.gmst -> truth.torque_B", ["orbit.gmst has 1 components", "truth.torque_B has 3"]),
])
def test_connections_are_checked_for_units(tmp_path, connection, words):
    path = scenario(tmp_path, f'stop_time = 2.0\nconnections = ["{connection}"]\n' + TWO)
    refused(cli("run", path, "--out", tmp_path / "o.mcap"), *words)
    assert files(tmp_path) == ["s.toml"]


def test_a_vector_of_another_frame_is_refused_between_project_fmus(tmp_path):
    text = (ROOT / "cosim" / "scenarios" / "paper-attitude-model4.toml").read_text().replace(
        '"truth.B_meas_B -> filter.B_meas_B"', '"orbit.B_N -> filter.B_meas_B"')
    refused(cli("run", scenario(tmp_path, text), "--out", tmp_path / "o.mcap"),
            "orbit.B_N is in frame N", "filter.B_meas_B in frame B")


@pytest.mark.parametrize("line, words", [
    ('allow_embedded_map = "false"', ["allow_embedded_map must be true or false",
                                      "a string 'false'"]),
    ('[build]\nconstelation = "one-per-face"', ["unknown key 'constelation' in [build]",
                                               "did you mean 'constellation'"]),
    ('[build]\nalbedo_map = ""\ncolour = 3', ["unknown key 'colour' in [build]"]),
    ('stop_tme = 3.0', ["unknown key 'stop_tme'", "did you mean 'stop_time'"]),
])
def test_a_value_of_the_wrong_type_or_a_misspelt_key_is_refused(tmp_path, line, words):
    text = (line + "\n" + DEMO) if not line.startswith("[") else DEMO + "\n" + line + "\n"
    refused(cli("run", scenario(tmp_path, text), "--out", tmp_path / "o.mcap"), "s.toml", *words)


def test_a_misspelt_log_key_is_refused(tmp_path):
    text = DEMO.replace('tf = { B = "truth.q_BN" }', 'tff = { B = "truth.q_BN" }')
    refused(cli("run", scenario(tmp_path, text), "--out", tmp_path / "o.mcap"),
            "unknown key 'tff' in [log]", "did you mean 'tf'")


def test_a_corrupt_map_or_a_missing_data_folder_is_an_error_not_the_embedded_map(tmp_path):
    corrupt = tmp_path / "maps"
    corrupt.mkdir()
    name = "Earth_ALB_2018_CERES_Clear_1x1.csv"
    (corrupt / name).write_bytes(b"0.1,0.2\n")
    env = {"XDG_DATA_HOME": str(tmp_path / "xdg")}
    refused(cli("run", "paper-attitude-ar", "--out", tmp_path / "a.mcap", "--stop-time", "2",
                env={**env, "ALBEDO_COSIM_DATA": str(corrupt)}),
            "css.albedo_map_file", name, "does not match the pinned")
    refused(cli("run", "paper-attitude-ar", "--out", tmp_path / "a.mcap", "--stop-time", "2",
                env={**env, "ALBEDO_COSIM_DATA": "/no/such/dir"}),
            "ALBEDO_COSIM_DATA = /no/such/dir is not a folder")
    assert files(tmp_path) == ["maps"]


def test_a_map_model_without_a_map_is_refused_where_the_user_asked_for_it(tmp_path):
    refused(cli("run", "demo", "--out", tmp_path / "a.mcap", "--stop-time", "2",
                "--set", "css.albedo_model=map"), "--set css.albedo_model=map", "needs a map")
    refused(cli("run", "paper-attitude-ar", "--out", tmp_path / "a.mcap", "--stop-time", "2",
                "--set", 'css.albedo_map_file=""'), "css.albedo_model = \"map\" needs a map")
    assert files(tmp_path) == []


def test_the_success_message_names_the_file_written(tmp_path, demo_log):
    refused(cli("plot", demo_log, "--signal", "css.I[1]", "--out", tmp_path / "p11"),
            "name an image file", "p11.png")
    status, out, err = cli("plot", demo_log, "--signal", "css.I[1]", "--out", tmp_path / "p11.png")
    assert status == 0 and out.strip() == f"wrote {tmp_path / 'p11.png'}", err
    assert files(tmp_path) == ["p11.png"]
    ssp = tmp_path / "x.ssp"
    status, out, err = cli("export-ssp", "demo", "--out", ssp)
    assert status == 0 and out.startswith(f"wrote {ssp} "), err
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(ssp.stat().st_mode) == 0o666 & ~umask         # like every other output
    assert zipfile.ZipFile(ssp).read("SystemStructure.ssd").startswith(b"<?xml")
    assert files(tmp_path) == ["p11.png", "x.ssp"]


# --- 4. bare Python errors --------------------------------------------------------------------
@pytest.mark.parametrize("text, words", [
    ('instances = ["orbit"]\n', ["instances must be a table of instances", "not an array"]),
    ('[instances.orbit]\nfmu = "OrbitEnvironment"\nparameters = 3\n',
     ["instances.orbit.parameters must be a table", "not an integer 3"]),
    ('connections = "a -> b"\n[instances.orbit]\nfmu = "OrbitEnvironment"\n',
     ["connections must be an array", "not a string 'a -> b'"]),
    ('connections = ["orbit.B_N truth.B_N"]\n' + TWO, ["connections (item 1)", "->"]),
    ('epoch_utc = 2018-06-01T00:00:00Z\n' + TWO, ["epoch_utc", "a TOML date-time", "quote it"]),
    ('[instances.orbit]\nfmu = "OrbitEnvironment"\nfmu = "x"\n', ["not valid TOML",
                                                                 "Cannot overwrite"]),
    ('[instances.a.b]\nfmu = "OrbitEnvironment"\n', ["instances.a", "needs fmu"]),
    ('[[faults]]\nsignal = "orbit.B_N"\nstart = 5.0\nstop = 1.0\nkind = "nan"\n' + TWO,
     ["faults (item 1)", "must be after start"]),
    ('[[faults]]\nsignal = "orbit.B_N"\nstart = 0.0\nstop = 1.0\nkind = "drift"\n' + TWO,
     ["faults (item 1).kind", "one of \"nan\", \"stuck\", \"offset\""]),
    ('[[faults]]\nsignal = "orbit.B_M"\nstart = 0.0\nstop = 1.0\nkind = "nan"\n' + TWO,
     ["faults (item 1).signal = 'orbit.B_M'", "no output 'B_M'", "did you mean 'B_N'"]),
    ('[[faults]]\nsignal = "orbit.B_N"\nstart = 0.0\nstop = 1.0\nkind = "offset"\n' + TWO,
     ["faults (item 1)", "needs value"]),
])
def test_a_malformed_scenario_is_one_line_naming_the_key(tmp_path, text, words):
    refused(cli("run", scenario(tmp_path, "stop_time = 2.0\n" + text), "--out",
                tmp_path / "o.mcap"), "s.toml", *words)


@pytest.mark.parametrize("args, words", [
    (["--set", "css.noise_std=[1,2]"], ["css.noise_std is a scalar Real", "is an array"]),
    (["--set", "truth.sigma_BN_0={a=1}"], ["--set truth.sigma_BN_0={a=1}", "must be a number"]),
    (["--set", "css"], ["must read INSTANCE.PARAM=VALUE"]),
    (["--set", "css.albedo_model=\"mpa\""], ["css.albedo_model = 'mpa'", "did you mean 'map'"]),
    (["--set", "css.noise_std=-0.1"], ["css.noise_std = -0.1 is outside its range >= 0"]),
    (["--seed", "-1"], ["--seed", "a whole number >= 0"]),
    (["--seed", "x"], ["--seed", "not a whole number"]),
])
def test_a_bad_command_line_value_is_one_line_naming_it(tmp_path, args, words):
    refused(cli("run", "demo", "--out", tmp_path / "o.mcap", "--stop-time", "2", *args), *words)
    assert files(tmp_path) == []


@pytest.mark.parametrize("args, words", [
    (["plot", "LOG", "--signal", "tf.rotation", "--out", "OUT/p.png"], ["/tf holds",
                                                                        "truth.q_BN"]),
    (["plot", "LOG", "--signal", "css", "--out", "OUT/p.png"], ["must read INSTANCE.VARIABLE"]),
    (["plot", "LOG", "--signal", "css.I[0]", "--out", "OUT/p.png"], ["numbered 1 to 24"]),
    (["plot", "OUT/none.mcap", "--signal", "css.I", "--out", "OUT/p.png"], ["none.mcap",
                                                                           "no such file"]),
    (["reproduce", "--out", "OUT/r", "--seeds", ""], ["--seeds", "whole numbers >= 0"]),
    (["reproduce", "--out", "OUT/r", "--orbits", "-1"], ["--orbits", "> 0"]),
    (["sweep", "altitude", "--lat", "1000", "--out", "OUT/s"], ["--lat", "-90 to 90"]),
    (["montecarlo", "demo", "--runs", "0", "--out", "OUT/m"], ["--runs", ">= 1"]),
    (["inspect", "OUT/none.mcap"], ["none.mcap", "no such file"]),
])
def test_other_commands_refuse_bad_arguments_in_one_line(tmp_path, demo_log, args, words):
    args = [str(demo_log) if a == "LOG" else a.replace("OUT", str(tmp_path)) for a in args]
    refused(cli(*args), *words)
    assert files(tmp_path) == []


def test_inspect_recovers_a_log_damaged_in_the_middle_and_says_where(tmp_path, demo_log):
    data = bytearray(demo_log.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 200] = bytes(b ^ 0x5A for b in data[middle:middle + 200])
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    status, out, err = cli("inspect", damaged)
    assert status == 0, err
    assert "DAMAGED" in out and "damage: bytes" in out and "is damaged" in out, out
    log = read_log(damaged)
    whole = read_log(demo_log)
    counts = {t: len(d.messages) for t, d in log.topics.items()}
    assert set(counts) == set(whole.topics) and 100 < min(counts.values()) < 201, counts
    for name, topic in log.topics.items():           # what is recovered is what was written
        kept = dict(zip(whole.topics[name].log_times, whole.topics[name].messages))
        assert all(kept[t] == m for t, m in zip(topic.log_times, topic.messages)), name
    assert "albedo-cosim-end" in log.metadata
    status, _, err = cli("plot", damaged, "--signal", "css.I[1]", "--out", tmp_path / "d.png")
    assert status == 0 and "is damaged, plotting what was recovered" in err, err


def test_inspect_refuses_what_is_not_mcap(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(np.random.default_rng(1).bytes(4096))
    for path in (empty, noise):
        refused(cli("inspect", path), str(path), "not an MCAP log")


def test_not_an_fmu_and_an_fmu_without_model_description(tmp_path):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip at all")
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("resources/x.txt", "x")
    for fmu, words in ((junk, "not a zip archive"), (empty, "no modelDescription.xml")):
        path = scenario(tmp_path, f'stop_time = 2.0\n[instances.a]\nfmu = "{fmu}"\n',
                        f"{fmu.stem}.toml")
        refused(cli("run", path, "--out", tmp_path / "o.mcap"), str(fmu), words)


def test_two_connections_into_one_input_are_refused_naming_both(tmp_path):
    path = scenario(tmp_path, 'stop_time = 2.0\nconnections = ["orbit.B_N -> truth.B_N", '
                    '"orbit.B_N -> truth.B_N"]\n' + TWO)
    refused(cli("run", path, "--out", tmp_path / "o.mcap"), "fed twice",
            "orbit.B_N -> truth.B_N")


def test_data_fetch_without_names_is_a_usage_error():
    refused(cli("data", "fetch"), "name the maps to fetch")


def test_reproduce_without_the_maps_refuses_with_the_command_to_run(tmp_path):
    """No data folder, an empty cache and an unreachable mirror: refused before anything runs."""
    env = {k: v for k, v in os.environ.items() if k != "ALBEDO_COSIM_DATA"}
    env.update(XDG_DATA_HOME=str(tmp_path / "data"),
               ALBEDO_COSIM_DATA_URL=(tmp_path / "no-mirror").as_uri())
    out = tmp_path / "paper"
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "reproduce", "--out", str(out),
                           "--runs", "1", "--seeds", "1"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    refused((done.returncode, done.stdout, done.stderr),
            "albedo-cosim data fetch Earth_ALB_2018_CERES_Clear_1x1.csv "
            "Earth_ALB_2018_CERES_All_1x1.csv Earth_ALB_2018_CERES_Clear_10x10.csv")
    assert not out.exists()


def test_a_run_that_completes_records_it(tmp_path):
    out = tmp_path / "complete.mcap"
    assert cli("run", "demo", "--out", out, "--stop-time", "3")[0] == 0
    end = read_log(out).metadata["albedo-cosim-end"]
    assert end["status"] == "completed" and json.loads(end["steps"]) == 3, end


# --- 5. the first hour's paper cuts ---------------------------------------------------------
def test_every_option_of_every_command_has_help():
    parser = make_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = [f"{name} {a.dest}" for name, p in sub.choices.items() for a in p._actions
               if not a.help and a.dest != "help"]
    assert not missing, missing


def test_scenarios_lists_whole_first_sentences():
    status, out, _ = cli("scenarios")
    assert status == 0
    entries, current = [], None
    for line in out.splitlines():
        if line.startswith(" "):
            current.append(line.strip())
        else:
            current = [line]
            entries.append(current)
    assert [e[0].split()[0] for e in entries][:5] == ["demo", "paper-albedo", "paper-attitude-ar",
                                                      "paper-attitude-miscal",
                                                      "paper-attitude-model4"]
    from cosim.runtime.scenario import load
    for entry in entries:
        name, text = entry[0].split()[0], " ".join(" ".join(entry).split()[5:])
        whole = " ".join(load(name).description.split())
        assert whole.startswith(text) and text.endswith("."), (name, text)   # whole sentences
        assert text.count("(") == text.count(")") and not text.endswith(("Sec.", "Fig.")), text


def test_inspect_lists_an_fmus_and_a_scenarios_parameters(tmp_path):
    from cosim.runtime.fmucache import project_fmu

    status, out, err = cli("inspect", project_fmu("CssAlbedo"))
    assert status == 0, err
    row = next(line for line in out.splitlines() if line.strip().startswith("albedo_model"))
    assert '"map"' in row and "map | lookup | constant | none" in row, row
    row = next(line for line in out.splitlines() if line.strip().startswith("noise_std"))
    assert "0.02" in row and " A " in row and ">= 0" in row, row
    status, out, err = cli("inspect", "paper-attitude-model4")
    assert status == 0, err
    row = next(line for line in out.splitlines() if line.strip().startswith("albedo_constant")
               and "scenario" in line)
    assert "0.29" in row and "0 .. 1" in row, row
    assert any(line.strip().startswith("seed") and "master" in line for line in out.splitlines())


def test_plot_and_build_follow_the_overwrite_rule(tmp_path, demo_log):
    png = tmp_path / "p.png"
    assert cli("plot", demo_log, "--signal", "css.I[1]", "--out", png)[0] == 0
    before = png.read_bytes()
    refused(cli("plot", demo_log, "--signal", "css.I[2]", "--out", png), "exists", "--force")
    assert png.read_bytes() == before
    assert cli("plot", demo_log, "--signal", "css.I[2]", "--out", png, "--force")[0] == 0
    assert png.read_bytes() != before
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    (fmus / "CssAlbedo.fmu").write_bytes(b"an older build")
    refused(cli("build", "--out", fmus), "CssAlbedo.fmu exists", "--force")
    assert files(fmus) == ["CssAlbedo.fmu"] and (fmus / "CssAlbedo.fmu").read_bytes() == \
        b"an older build"


def test_a_parameter_the_fmu_refuses_reaches_a_plain_fmpy_user(tmp_path):
    """FMPy's default is logging off, and pythonfmu then passes no message on: the reason is
    written to stderr as well, so that 'status 4 (fatal)' does not come alone."""
    from cosim.runtime.fmucache import project_fmu

    code = ("import os, sys\nfrom fmpy import simulate_fmu\ntry:\n"
            f"    simulate_fmu({str(project_fmu('CssAlbedo'))!r}, stop_time=2, step_size=1, "
            "start_values={'albedo_model': 'bogus'})\nexcept Exception as exc:\n"
            "    print('raised', exc)\n")
    env = {k: v for k, v in os.environ.items() if k != "ALBEDO_COSIM_FMU_STDERR"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=300)
    assert "raised" in done.stdout and "status 4" in done.stdout, done.stdout
    assert "albedo_model='bogus': choose one of map, lookup, constant, none" in done.stderr, \
        done.stderr


def test_the_user_guide_documents_the_exit_codes_and_the_overwrite_rule():
    guide = (ROOT / "docs" / "user-guide.md").read_text()
    for words in ("0 done", "1 failed while running", "2 bad input", "130", "143",
                  "--force", ".partial."):
        assert words in guide, words
    assert "fmpy dump" not in guide and "13 instances" not in guide


@pytest.mark.parametrize("script", ["benchmarks/estimator_targets.py",
                                    "examples/identify_filter_constants.py",
                                    "examples/identify_onboard_albedo.py",
                                    "examples/identify_ar_prior.py",
                                    "examples/albedo_signal_bound.py", "examples/svd_bounds.py"])
def test_a_script_that_measures_the_papers_numbers_refuses_to_run_without_the_ceres_map(tmp_path,
                                                                                        script):
    """Its scenarios allow the embedded map (with a note in the log only): without this check a
    missing map gave the wrong model's numbers (the onboard lookup model scored against itself)."""
    empty = tmp_path / "no-maps"
    empty.mkdir()
    env = {**os.environ, "ALBEDO_COSIM_DATA": str(empty), "XDG_DATA_HOME": str(empty),
           "ALBEDO_COSIM_DATA_URL": (tmp_path / "no-mirror").as_uri()}
    args = ["table5"] if "estimator_targets" in script else []
    done = subprocess.run([sys.executable, str(ROOT / script), *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2 and len(lines) == 1, (done.returncode, done.stderr)
    assert lines[0].startswith(f"{script} needs the CERES maps Earth_ALB_2018_CERES_Clear_1x1.csv"), lines
    assert "albedo-cosim data fetch Earth_ALB_2018_CERES_Clear_1x1.csv" in lines[0], lines
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert written == [], written                  # no log, no map, nothing run
