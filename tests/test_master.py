"""The co-simulation master with real FMUs, read back from its MCAP logs."""

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import wait_for_size
from cosim import run_scenario
from cosim.runtime.master import RunError, run as run_master
from cosim.runtime.mcapread import read_log
from cosim.runtime.scenario import ScenarioError, apply_overrides, load
from fmus.common.attitude import mrp_to_dcm

HERE = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def fmu_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory):
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    path = tmp_path_factory.mktemp("demo") / "demo.mcap"
    sc = load("demo", stop_time=60.0)
    from cosim.runtime.master import run
    summary = run(sc, path, say=lambda line: None)
    return path, summary


def test_topics_counts_times_and_schemas(demo_log):
    jsonschema = pytest.importorskip("jsonschema")
    path, summary = demo_log
    log = read_log(path)
    assert log.complete
    assert set(log.topics) == {"/orbit", "/truth", "/css", "/model4", "/tf"}
    epoch_ns = 1527811200 * 10**9
    for name, topic in log.topics.items():
        assert len(topic.messages) == 61, name
        assert topic.log_times == [epoch_ns + k * 10**9 for k in range(61)], name
        validator = jsonschema.Draft202012Validator(topic.schema)
        for message in topic.messages[::10]:
            validator.validate(message)
    css = log.topics["/css"]
    assert css.schema["properties"]["I"]["maxItems"] == 24
    assert css.schema["properties"]["I"]["description"].startswith("[A] ")
    assert log.topics["/tf"].messages[3]["child_frame_id"] == "B"
    meta = log.metadata["albedo-cosim"]
    assert "name = \"demo\"" in meta["scenario"] and json.loads(meta["order"]) == summary.order
    assert json.loads(meta["versions"])["fmpy"]
    assert set(json.loads(meta["instance_seeds"])) == {"truth", "css", "model4"}


def test_signals_are_wired_in_gauss_seidel_order(demo_log):
    log = read_log(demo_log[0])
    orbit, truth, css = log.instance("orbit"), log.instance("truth"), log.instance("css")
    for k in (0, 1, 30, 60):
        to_sun = orbit["r_SN_N"][k] - orbit["r_BN_N"][k]
        expected = mrp_to_dcm(truth["sigma_BN"][k]) @ (to_sun / np.linalg.norm(to_sun))
        assert np.allclose(css["sHat_B"][k], expected, atol=1e-12), k
    tf = log.topics["/tf"].messages[20]["rotation"]
    assert np.allclose([tf[a] for a in "xyzw"], truth["q_BN"][20])
    assert np.allclose(log.instance("model4")["I_albedo"][10] > 0, css["I_albedo"][10] > 0)


def test_same_seed_same_messages_other_seed_other_noise(tmp_path):
    def messages(seed, name):
        path = tmp_path / name
        sc = load("demo", stop_time=20.0, seed=seed)
        from cosim.runtime.master import run
        run(sc, path, say=lambda line: None)
        log = read_log(path)
        return {t: topic.messages for t, topic in log.topics.items()}
    a, b, c = messages(5, "a.mcap"), messages(5, "b.mcap"), messages(6, "c.mcap")
    assert a == b
    assert a["/orbit"] == c["/orbit"] and a["/css"] != c["/css"] and a["/truth"] != c["/truth"]


def test_run_scenario_api_returns_numpy_signals(tmp_path):
    result = run_scenario("demo", stop_time=10.0, out=tmp_path / "api.mcap")
    truth = result.instance("truth")
    assert truth["sigma_BN"].shape == (11, 3) and truth["time"][-1] == 10.0
    t, i3 = result.signal("css.I[3]")
    assert i3.shape == (11,) and np.all(np.isfinite(i3))


def _user_fmu(tmp_path):
    """A user's FMU built with pythonfmu directly, not by albedo-cosim's build, in a fresh
    interpreter: a test process that already loaded a pythonfmu FMU may import the copy of
    pythonfmu (without binaries) that FMU put on sys.path."""
    code = ("import sys; from pythonfmu.builder import FmuBuilder; "
            "print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2]))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", code, str(HERE / "slaves" / "spin_dynamics.py"),
                           str(tmp_path)], capture_output=True, text=True, env=env,
                          cwd=str(tmp_path))
    assert done.returncode == 0, done.stderr
    return Path(done.stdout.strip().splitlines()[-1])


def _scenario_file(tmp_path, body):
    path = tmp_path / "user.toml"
    path.write_text(body)
    return path


USER_SCENARIO = """
name = "user"
epoch_utc = "2018-06-01T00:00:00Z"
step_size = 1.0
stop_time = 20.0
seed = 3
connections = [
  "orbit.r_BN_N -> css.r_BN_N", "orbit.r_SN_N -> css.r_SN_N", "orbit.shadow -> css.shadow",
  "orbit.gmst -> css.gmst", "spin.sigma_BN -> css.sigma_BN", "spin.field_N -> truth.B_N",
]
[instances.orbit]
fmu = "OrbitEnvironment"
[instances.spin]
fmu = "SpinDynamics.fmu"
parameters = { rate = 0.02, nan_after = NAN_AFTER }
[instances.truth]
fmu = "AttitudeTruth"
[instances.css]
fmu = "CssAlbedo"
parameters = { albedo_model = "lookup" }
"""


def test_a_users_own_fmu_drops_in_for_the_dynamics(tmp_path):
    _user_fmu(tmp_path)
    path = _scenario_file(tmp_path, USER_SCENARIO.replace("NAN_AFTER", "1e9"))
    result = run_scenario(path, out=tmp_path / "user.mcap")
    spin, css, orbit = result.instance("spin"), result.instance("css"), result.instance("orbit")
    assert np.allclose(spin["sigma_BN"][10], [0, 0, math.tan(0.2 / 4)])
    to_sun = orbit["r_SN_N"][10] - orbit["r_BN_N"][10]
    assert np.allclose(css["sHat_B"][10], mrp_to_dcm(spin["sigma_BN"][10]) @ to_sun / np.linalg.norm(to_sun))


def test_an_fmu_failing_at_step_k_keeps_the_log_and_names_instance_and_time(tmp_path):
    _user_fmu(tmp_path)
    path = _scenario_file(tmp_path, USER_SCENARIO.replace("NAN_AFTER", "7.5"))
    log_path = tmp_path / "fail.mcap"
    with pytest.raises(RunError) as info:
        run_scenario(path, out=log_path)
    message = str(info.value)
    # spin's field turns NaN at t = 8 s (its step 7 -> 8); truth refuses its own step 7 -> 8
    assert "instance 'truth'" in message and "at t=7 s" in message and "B_N[1] is nan" in message
    assert "in the step from t=7.0 s to t=8.0 s" in message
    assert info.value.instance == "truth" and info.value.step == 7
    log = read_log(log_path)
    assert log.complete and len(log.topics["/truth"].messages) == 8       # t = 0 .. 7 s
    assert "albedo-cosim-failure" in log.metadata


def test_a_loop_is_broken_with_a_one_step_delay_and_reported(tmp_path):
    """paper-attitude-model4: model4 (declared first) evaluates Model 4 at the filter's attitude,
    and the filter uses model4's albedo: model4 takes the filter's estimate of the step before."""
    notes = []
    from cosim.runtime.master import run
    summary = run(load("paper-attitude-model4", stop_time=5.0), tmp_path / "loop.mcap",
                  say=notes.append)
    assert summary.order == ["orbit", "truth", "css", "model4", "filter"]
    assert summary.delayed == ["filter.sigma_BN_est -> model4.sigma_BN"]
    assert any("one-step delay" in n and "filter.sigma_BN_est -> model4.sigma_BN" in n
               for n in notes)
    log = read_log(tmp_path / "loop.mcap")
    orbit, model4, est = log.instance("orbit"), log.instance("model4"), log.instance("filter")
    for k in (1, 2, 3):
        to_sun = orbit["r_SN_N"][k + 1] - orbit["r_BN_N"][k + 1]
        previous = mrp_to_dcm(est["sigma_BN_est"][k]) @ (to_sun / np.linalg.norm(to_sun))
        current = mrp_to_dcm(est["sigma_BN_est"][k + 1]) @ (to_sun / np.linalg.norm(to_sun))
        assert np.allclose(model4["sHat_B"][k + 1], previous, atol=1e-12), k
        assert not np.allclose(model4["sHat_B"][k + 1], current, atol=1e-9), k


@pytest.mark.parametrize("overrides, words", [
    (["truht.seed=3"], "no instance 'truht' (did you mean 'truth'?)"),
    (["truth.gyro_nosie_std=1e-4"], "did you mean 'gyro_noise_std'"),
    (["truth.seed=abc"], "truth.seed takes an Integer; 'abc' (str) does not fit"),
    (["truth.gyro_noise_std=true"], "takes a Real; True (bool)"),
    (["css.I[1]=1.0"], "is an output and cannot be set"),
])
def test_bad_overrides_are_refused_with_suggestions(tmp_path, overrides, words):
    sc = apply_overrides(load("demo", stop_time=2.0), overrides) if "truht" not in overrides[0] else None
    if sc is None:
        with pytest.raises(ScenarioError, match=words.replace("(", r"\(").replace(")", r"\)").replace("?", r"\?")):
            apply_overrides(load("demo", stop_time=2.0), overrides)
        return
    from cosim.runtime.master import run
    with pytest.raises(ScenarioError) as info:
        run(sc, tmp_path / "x.mcap", say=lambda line: None)
    assert words in str(info.value)


def test_bad_connections_and_unknown_scenario(tmp_path):
    with pytest.raises(ScenarioError, match="built-in: .*demo"):
        load("paper-albedoo")
    with pytest.raises(ScenarioError, match="did you mean 'paper-albedo'"):
        load("paper-albedoo")
    path = _scenario_file(tmp_path, """
stop_time = 2.0
connections = ["orbit.r_BN -> css.r_BN_N"]
[instances.orbit]
fmu = "OrbitEnvironment"
[instances.css]
fmu = "CssAlbedo"
""")
    from cosim.runtime.master import run
    with pytest.raises(ScenarioError, match="has no output 'r_BN'.*did you mean 'r_BN_N'"):
        run(load(path), None, say=lambda line: None)


def test_missing_map_falls_back_only_where_allowed(tmp_path, monkeypatch):
    """The embedded map stands in for a scenario's own map when the scenario allows it, never
    for one the user named with --set."""
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(tmp_path))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    from cosim.runtime.master import run
    sc = load("paper-attitude-model4", stop_time=2.0)          # its css names the CERES map
    sc.allow_embedded_map = False
    with pytest.raises(ScenarioError, match="css.albedo_map_file: albedo map Earth_ALB"):
        run(sc, tmp_path / "a.mcap", say=lambda line: None)
    sc.allow_embedded_map = True
    notes = []
    run(sc, tmp_path / "b.mcap", say=notes.append)
    assert any("is not at hand; this scenario allows the embedded map" in n for n in notes)
    meta = read_log(tmp_path / "b.mcap").metadata["albedo-cosim"]
    assert "allows the embedded map" in meta["notes"]
    sc = apply_overrides(load("paper-attitude-model4", stop_time=2.0),
                         ["css.albedo_map_file=Earth_ALB_2018_CERES_Clear_1x1.csv"])
    assert sc.allow_embedded_map
    with pytest.raises(ScenarioError, match="css.albedo_map_file: albedo map Earth_ALB"):
        run(sc, tmp_path / "c.mcap", say=lambda line: None)


def _cli(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def test_a_killed_run_keeps_its_earlier_messages(tmp_path):
    """SIGKILL leaves the log under its visible partial name, readable up to its last chunk;
    the next run on that --out says so instead of replacing it."""
    out = tmp_path / "killed.mcap"
    partial = tmp_path / "killed.partial.mcap"
    proc = _cli("run", "demo", "--out", str(out), "--stop-time", "100000")
    wait_for_size(partial, 400_000, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    before = partial.read_bytes()
    again = _cli("run", "demo", "--out", str(out), "--stop-time", "2")
    _, stderr = again.communicate(timeout=120)
    assert again.returncode == 2 and "left from a command that was killed" in stderr, stderr
    assert partial.read_bytes() == before and not out.exists()
    log = read_log(partial)
    assert not log.complete
    counts = {t: len(d.messages) for t, d in log.topics.items()}
    assert min(counts.values()) > 50, counts
    times = log.topics["/truth"].log_times
    assert times == sorted(times) and times[1] - times[0] == 10**9
    assert "albedo-cosim" in log.metadata


def test_ctrl_c_finishes_the_file_and_exits_130(tmp_path):
    out = tmp_path / "interrupted.mcap"
    proc = _cli("run", "demo", "--out", str(out), "--stop-time", "100000")
    wait_for_size(tmp_path / "interrupted.partial.mcap", 200_000, proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    assert "interrupted (Ctrl-C (SIGINT)) after" in stderr and "is complete up to" in stderr
    log = read_log(out)
    assert log.complete and len(log.topics["/orbit"].messages) > 50
    end = log.metadata["albedo-cosim-end"]
    assert end["status"] == "interrupted" and end["reason"] == "Ctrl-C (SIGINT)", end
    assert 0 < int(end["steps"]) < int(end["planned_steps"]) == 100000, end
    assert float(end["end_time_s"]) == int(end["steps"]) * 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["interrupted.mcap"]


def test_cli_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "exists.mcap"
    out.write_bytes(b"precious")
    proc = _cli("run", "demo", "--out", str(out), "--stop-time", "2")
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "--force" in stderr
    assert out.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists.mcap"]
    proc = _cli("run", "demo", "--out", str(out), "--stop-time", "2", "--force")
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert read_log(out).complete


def test_cli_scenarios_inspect_and_plot(tmp_path, demo_log):
    proc = _cli("scenarios")
    stdout, _ = proc.communicate(timeout=60)
    assert "demo" in stdout and "paper-albedo" in stdout
    proc = _cli("inspect", str(demo_log[0]))
    stdout, _ = proc.communicate(timeout=60)
    assert "complete" in stdout and "/css" in stdout and "61" in stdout and "time span" in stdout
    png = tmp_path / "plot.png"
    proc = _cli("plot", str(demo_log[0]), "--signal", "truth.omega_BN_B", "--signal", "css.I[13]",
                "--out", str(png))
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert png.read_bytes()[:4] == b"\x89PNG"
    proc = _cli("plot", str(demo_log[0]), "--signal", "truth.omega", "--out",
                str(tmp_path / "other.png"))
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "no field 'omega'" in stderr


def test_a_filter_built_for_another_constellation_is_refused_with_both_counts(tmp_path):
    """An AttitudeFilter built from the one-per-face constellation (6 photodiodes) wired to the
    24-photodiode CssAlbedo: refused at set-up, naming both counts; nothing runs."""
    from cosim.runtime.build import build_fmu

    filter_fmu = build_fmu("AttitudeFilter", tmp_path / "six", constellation="one-per-face")
    sc = load("paper-attitude-model4", stop_time=2.0)
    sc.instances["filter"].fmu = str(filter_fmu)
    with pytest.raises(ScenarioError) as info:
        run_master(sc, tmp_path / "mismatch.mcap", say=lambda line: None)
    message = str(info.value)
    assert "css.I has 24 components, filter.I has 6" in message, message
    assert "different constellations" in message, message


def test_shared_values_reach_their_targets_and_a_mismatch_is_in_the_metadata(tmp_path):
    sc = apply_overrides(load("paper-attitude-model4", stop_time=3.0),
                         ["shared.css_noise_std=0.03"])
    run_master(sc, tmp_path / "shared.mcap", say=lambda line: None)
    meta = read_log(tmp_path / "shared.mcap").metadata["albedo-cosim"]
    shared = json.loads(meta["shared"]) if isinstance(meta["shared"], str) else meta["shared"]
    assert shared["css_noise_std"] == {"css.noise_std": 0.03, "filter.css_noise_std": 0.03}
    sc = apply_overrides(load("paper-attitude-model4", stop_time=3.0),
                         ["filter.css_noise_std=0.05"])
    run_master(sc, tmp_path / "mismatch.mcap", say=lambda line: None)
    meta = read_log(tmp_path / "mismatch.mcap").metadata["albedo-cosim"]
    assert "shared css_noise_std differs between its targets" in meta["notes"], meta["notes"]
    with pytest.raises(ScenarioError, match="shares no 'css_noise'"):
        apply_overrides(load("paper-attitude-model4"), ["shared.css_noise=0.1"])
