"""Bad input at the command line: exit 2, one line naming the input, no traceback; an existing
--out survives any run that fails before it steps, byte for byte."""

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from cosim.runtime.mcapread import read_log

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def fmu_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)], cwd=cwd or ROOT,
                          capture_output=True, text=True, timeout=600)


def refused(done, *words):
    """Exit 2, no traceback, and one error line holding ``words``."""
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(errors) == 1, done.stderr
    for word in words:
        assert word in errors[0], (word, errors[0])


@pytest.fixture
def old_log(tmp_path):
    path = tmp_path / "old.mcap"
    done = cli("run", "demo", "--out", path, "--stop-time", "3")
    assert done.returncode == 0, done.stderr
    return path, path.read_bytes()


@pytest.mark.parametrize("args, words", [
    (["--set", "css.noise_sdt=0.1"], ["css.noise_sdt", "noise_std"]),          # misspelt name
    (["--set", "css.albedo_map_file=/no/such/map.csv"], ["/no/such/map.csv", "does not exist"]),
    (["--set", "truth.seed=99999999999"], ["truth.seed", "32 bits"]),
    (["--stop-time", "inf"], ["stop time", "finite"]),
    (["--set", 'orbit.epoch_utc="2100-01-01T00:00:00Z"'], ["orbit"]),           # refused at init
])
def test_a_failed_force_run_leaves_the_old_file_as_it_was(old_log, args, words):
    path, before = old_log
    done = cli("run", "demo", "--out", path, "--force", *args)
    refused(done, *words)
    assert path.read_bytes() == before
    assert not [p for p in path.parent.iterdir() if ".partial" in p.name]


def test_a_missing_map_named_by_the_user_is_not_replaced_by_the_embedded_one(tmp_path):
    done = cli("run", "paper-attitude-model4", "--out", tmp_path / "x.mcap", "--stop-time", "2",
               "--set", "css.albedo_map_file=/no/such/map.csv")
    refused(done, "css.albedo_map_file", "/no/such/map.csv")
    assert "data fetch /no" not in done.stderr


def test_not_an_fmu_and_an_fmu_without_model_description(tmp_path):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip at all")
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("resources/x.txt", "x")
    for fmu, words in ((junk, "not a zip archive"), (empty, "no modelDescription.xml")):
        scenario = tmp_path / f"{fmu.stem}.toml"
        scenario.write_text(f'stop_time = 2.0\n[instances.a]\nfmu = "{fmu}"\n')
        refused(cli("run", scenario, "--out", tmp_path / "o.mcap"), str(fmu), words)


def test_two_connections_into_one_input_are_refused_naming_both(tmp_path):
    scenario = tmp_path / "twice.toml"
    scenario.write_text('stop_time = 2.0\nconnections = ["orbit.B_N -> truth.B_N", '
                        '"orbit.r_BN_N -> truth.B_N"]\n[instances.orbit]\nfmu = "OrbitEnvironment"'
                        '\n[instances.truth]\nfmu = "AttitudeTruth"\n')
    refused(cli("run", scenario, "--out", tmp_path / "o.mcap"), "fed twice",
            "orbit.B_N -> truth.B_N", "orbit.r_BN_N -> truth.B_N")


def test_plot_indices_are_one_based_and_range_checked(old_log, tmp_path):
    path, _ = old_log
    ok = cli("plot", path, "--signal", "css.I[1]", "--out", tmp_path / "ok.png")
    assert ok.returncode == 0, ok.stderr
    for spec in ("css.I[0]", "css.I[-3]", "css.I[99]"):
        refused(cli("plot", path, "--signal", spec, "--out", tmp_path / "p.png"), spec,
                "numbered 1 to 24")
    refused(cli("plot", path, "--signal", "nosuch.x", "--out", tmp_path / "p.png"), "/nosuch")


def test_inspect_refuses_what_is_not_mcap_and_reads_a_killed_run(tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(os.urandom(4096))
    for path in (empty, noise):
        refused(cli("inspect", path), str(path), "not an MCAP log")
    killed = tmp_path / "killed.mcap"
    run = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "demo", "--out", killed,
                            "--stop-time", "100000"], cwd=ROOT, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and (not killed.exists() or killed.stat().st_size < 200_000):
        time.sleep(0.2)
    run.send_signal(signal.SIGKILL)
    run.wait()
    done = cli("inspect", killed)
    assert done.returncode == 0 and "INCOMPLETE" in done.stdout, (done.stdout, done.stderr)


def test_data_fetch_without_names_is_a_usage_error():
    refused(cli("data", "fetch"), "name the maps to fetch")


def test_an_interrupted_run_records_where_and_why_it_stopped(tmp_path):
    out = tmp_path / "stopped.mcap"
    run = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "demo", "--out", out,
                            "--stop-time", "100000"], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 100_000):
        time.sleep(0.2)
    run.send_signal(signal.SIGINT)
    assert run.wait(timeout=120) == 130
    end = read_log(out).metadata["albedo-cosim-end"]
    assert end["status"] == "interrupted" and "SIGINT" in end["reason"], end
    assert 0 < int(end["steps"]) < int(end["planned_steps"]) == 100000, end
    assert float(end["end_time_s"]) == int(end["steps"]) * 1.0
    complete = tmp_path / "complete.mcap"
    assert cli("run", "demo", "--out", complete, "--stop-time", "3").returncode == 0
    end = read_log(complete).metadata["albedo-cosim-end"]
    assert end["status"] == "completed" and json.loads(end["steps"]) == 3, end


def test_reproduce_without_the_maps_refuses_with_the_command_to_run(tmp_path):
    """No data folder, an empty cache and an unreachable mirror: refused before anything runs."""
    env = {k: v for k, v in os.environ.items() if k != "ALBEDO_COSIM_DATA"}
    env.update(XDG_DATA_HOME=str(tmp_path / "data"),
               ALBEDO_COSIM_DATA_URL=(tmp_path / "no-mirror").as_uri())
    out = tmp_path / "paper"
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "reproduce", "--out", str(out),
                           "--runs", "1", "--seeds", "1"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    refused(done, "albedo-cosim data fetch Earth_ALB_2018_CERES_Clear_1x1.csv "
            "Earth_ALB_2018_CERES_All_1x1.csv Earth_ALB_2018_CERES_Clear_10x10.csv")
    assert not out.exists()
