"""Reviewing a run: /scene and the attitude error read by Foxglove's own libraries, the layout;
checkpoints in the log and resume, bit for bit, also after SIGKILL."""

import fcntl
import hashlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import ALBEDO_DATA
from cosim.runtime.mcapread import raw_topics, read_log, run_topics

HERE = Path(__file__).resolve().parent
CHECKER = HERE / "node" / "foxglove_check.mjs"
#: Foxglove's libraries, pinned: the MCAP reader, its decompressors, the published schemas
NODE_PACKAGES = ("@mcap/core@2.2.2", "@mcap/support@1.1.0", "@foxglove/schemas@2.1.0",
                 "ajv@8.20.0")
#: short runs (300 s, a checkpoint every 50 s): the issue's 2000-s case, resumed at 1000 s and
#: after a SIGKILL 4 s in, is benchmarks/check_resume.py (docs/benchmarks.md)
STOP, EVERY = 300, 50


@pytest.fixture(scope="module", autouse=True)
def environment(tmp_path_factory):
    """The same environment for the module's runs (module fixtures included) and its resumes."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
        if ALBEDO_DATA.is_dir():
            patch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
        yield


def cli(*args, check=True, env=None):
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=900)
    if check and proc.returncode != 0:
        raise AssertionError(f"albedo-cosim {' '.join(map(str, args))}: exit {proc.returncode}\n"
                             f"{proc.stderr[-3000:]}")
    return proc


# --- Foxglove's own reader and schemas ---------------------------------------------------------
@pytest.fixture(scope="session")
def foxglove():
    """``check(log)``: the JSON the Node checker prints for a log, with Foxglove's libraries
    installed once into a cache folder (keyed by their pinned versions)."""
    npm, node = shutil.which("npm"), shutil.which("node")
    if not npm or not node:
        pytest.skip("node and npm are needed for Foxglove's own libraries")
    key = hashlib.sha256(" ".join(NODE_PACKAGES).encode()).hexdigest()[:12]
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = base / "albedo-cosim" / f"foxglove-node-{key}"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)        # one install at a time, however many sessions
        if not (folder / "node_modules" / ".complete").exists():
            (folder / "package.json").write_text('{"name": "foxglove-check", "private": true}\n')
            for attempt in range(2):
                proc = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--silent",
                                       "--prefix", str(folder), *NODE_PACKAGES],
                                      capture_output=True, text=True, timeout=300)
                if proc.returncode == 0:
                    break
            assert proc.returncode == 0, f"npm install failed: {proc.stderr[-2000:]}"
            (folder / "node_modules" / ".complete").write_text(" ".join(NODE_PACKAGES))
    script = folder / CHECKER.name
    shutil.copyfile(CHECKER, script)

    def check(log):
        proc = subprocess.run([node, str(script), str(log)], capture_output=True, text=True,
                              timeout=300, cwd=folder)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(proc.stdout)
    return check


@pytest.fixture(scope="module")
def review_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("review") / "ar.mcap"
    cli("run", "paper-attitude-ar", "--stop-time", STOP, "--out", path)
    return path


def test_scene_is_read_by_foxglove_and_valid_against_its_schema(review_log, foxglove):
    result = foxglove(review_log)
    assert result["indexed"], result
    topics = result["topics"]
    assert topics["/scene"] == {"schema": "foxglove.SceneUpdate", "count": STOP + 1}, topics
    assert topics["/filter/attitude_error"]["count"] == STOP + 1, topics
    assert topics["/tf"] == {"schema": "foxglove.FrameTransform", "count": 2 * STOP + 2}, topics
    assert result["scene_messages"] == STOP + 1 and result["scene_errors"] == [], result["scene_errors"]
    vectors, cones = result["last"]
    assert vectors["id"] == "vectors" and vectors["frame_id"] == "B" and vectors["frame_locked"]
    assert vectors["arrows"] == 6, vectors
    labels = " | ".join(vectors["texts"])
    for word in ("sun (true)", "sun (estimated)", "B field (true)", "B field (estimated)",
                 "albedo (true)", "albedo (estimated)"):
        assert word in labels, labels
    assert cones["id"] == "css_fov" and cones["cylinders"] == 24, cones


def test_foxglove_schema_refuses_a_broken_scene(tmp_path, foxglove):
    """The check can fail: a SceneEntity without the lists the schema requires is refused."""
    from cosim.runtime.mcaplog import McapLog
    from cosim.runtime.scene import SCENE_SCHEMA, entity

    path = tmp_path / "broken.mcap"
    with McapLog(str(path)) as log:
        log.add_channel("/scene", "foxglove.SceneUpdate", SCENE_SCHEMA)
        good = entity(10**9, "ok")
        bad = entity(10**9, "bad")
        del bad["models"]
        bad["frame_locked"] = "yes"
        log.write_topic("/scene", 10**9, {"deletions": [], "entities": [good]})
        log.write_topic("/scene", 2 * 10**9, {"deletions": [], "entities": [bad]})
    result = foxglove(path)
    assert result["scene_messages"] == 2
    assert len(result["scene_errors"]) == 1 and "models" in result["scene_errors"][0], result


def test_scene_geometry_against_the_models(review_log):
    """The arrows and cones against what the models say: the true sun arrow along the CSS's own
    sHat_B, the estimated one turned by the filter's estimate, cones along -normal with the
    photodiodes' half angle, the albedo arrows along albedo_B and albedo_est_B."""
    from cosim.runtime.scene import ALBEDO_SCALE, constellation_of
    from cosim.runtime.scenario import load
    from cosim.runtime.master import resolve_fmu
    from fmus.common.attitude import mrp_to_dcm

    log = read_log(review_log)
    scenes = log.topics["/scene"].messages
    css, orbit, est = log.instance("css"), log.instance("orbit"), log.instance("filter")

    def direction(arrow):
        q = arrow["pose"]["orientation"]
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        # the arrow's +x turned by its quaternion
        return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])

    for k in (5, 100, 300):
        vectors, cones = scenes[k]["entities"]
        arrows = vectors["arrows"]
        assert np.allclose(direction(arrows[0]), css["sHat_B"][k], atol=1e-9), k
        s_est = mrp_to_dcm(est["sigma_BN_est"][k]) @ orbit["sHat_N"][k]
        assert np.allclose(direction(arrows[2]), s_est, atol=1e-9), k
        a = css["albedo_B"][k]
        assert np.allclose(direction(arrows[4]), a / np.linalg.norm(a), atol=1e-9)
        total = arrows[4]["shaft_length"] + arrows[4]["head_length"]
        assert math.isclose(total, ALBEDO_SCALE * np.linalg.norm(a), rel_tol=1e-12)
    sc = load("paper-attitude-ar")
    constellation = constellation_of(resolve_fmu(sc, "CssAlbedo"))
    cones = scenes[50]["entities"][1]["cylinders"]
    for cyl, n, fov in zip(cones, constellation.normals_B, constellation.fov):
        q = cyl["pose"]["orientation"]
        x, y, z, w = q["x"], q["y"], q["z"], q["w"]
        axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        assert np.allclose(axis, -n, atol=1e-12)          # the apex (top) towards the body
        assert cyl["top_scale"] == 0.0 and cyl["bottom_scale"] == 1.0
        half = math.atan2(cyl["size"]["x"] / 2, cyl["size"]["z"])
        assert math.isclose(half, fov, rel_tol=1e-12), (half, fov)


def test_used_marks_follow_the_filter(review_log):
    """A cone is marked used only while the filter used photodiodes (css_used > 0); the marked
    ones are lit at the estimate with a positive current; the count of marks is at least the
    filter's own count (the filter's margin and gate can only remove photodiodes)."""
    log = read_log(review_log)
    scenes = log.topics["/scene"].messages
    est, css = log.instance("filter"), log.instance("css")
    same = 0
    for k, scene in enumerate(scenes[1:], start=1):
        cones = scene["entities"][1]
        marks = [t["text"].endswith(" used") for t in cones["texts"][:24]]
        used = est["css_used"][k]
        if used == 0:
            assert not any(marks), k
        else:
            assert sum(marks) >= used, (k, sum(marks), used)
            assert all(css["I"][k][i] > 0 for i in range(24) if marks[i]), k
        same += sum(marks) == used
        assert cones["texts"][-1]["text"] == f"filter used {used:.0f}; lit at the estimate " \
                                             f"{sum(marks)}"
    # measured, printed for the record: how often the marks are exactly the filter's count
    print(f"marks equal to css_used at {same} of {len(scenes) - 1} steps")
    assert same > 0


def test_attitude_error_topic_against_the_evaluation(review_log):
    """error_deg is the rotation vector of the evaluation's attitude error; its norm the angle;
    the 3-sigma bounds are 3 sqrt(diag(G P G^T)), G = 4 [B(sigma)]^T / (1 + |sigma|^2)^2."""
    from cosim.analysis.evaluate import attitude_errors, mrp_covariance
    from fmus.common.attitude import mrp_kinematics

    log = read_log(review_log)
    topic = log.instance("filter/attitude_error")
    series = attitude_errors(log, until=1e9)["series_deg"]
    assert np.allclose(topic["angle_deg"], series, atol=1e-9)
    assert np.allclose(np.linalg.norm(topic["error_deg"], axis=1), topic["angle_deg"], atol=1e-9)
    est = log.instance("filter")
    for k in (1, 50, 300):
        s = est["sigma_BN_est"][k]
        G = 4.0 * mrp_kinematics(s).T / (1.0 + s @ s) ** 2
        std = np.sqrt(np.diag(G @ mrp_covariance(est, k) @ G.T))
        assert np.allclose(topic["plus_3sigma_deg"][k], 3 * np.degrees(std), rtol=1e-9)
        assert np.allclose(topic["minus_3sigma_deg"][k], -3 * np.degrees(std), rtol=1e-9)
    inside = np.mean(np.abs(topic["error_deg"][20:]) <= topic["plus_3sigma_deg"][20:])
    print(f"attitude error inside the filter's 3 sigma: {inside:.1%} of the axis samples")


def test_scene_parts_follow_the_instances(tmp_path):
    """demo has no estimators: the true arrows and the cones, no estimated ones, no error
    topic; scene = false writes none; a [log] scene naming a wrong instance is refused."""
    path = tmp_path / "demo.mcap"
    cli("run", "demo", "--stop-time", 5, "--out", path)
    log = read_log(path)
    assert "/scene" in log.topics and not any(t.endswith("attitude_error") for t in log.topics)
    vectors, cones = log.topics["/scene"].messages[3]["entities"]
    assert [t["text"] for t in vectors["texts"]] == ["sun (true)", "B field (true)",
                                                     "albedo (true) " + vectors["texts"][2]["text"]
                                                     .split(" ")[-2] + " A"]
    assert cones["texts"][-1]["text"].startswith("face6")          # no filter: no count
    text = (Path(__file__).parents[1] / "cosim" / "scenarios" / "demo.toml").read_text()
    off = tmp_path / "off.toml"
    off.write_text(text.replace("[log]", "[log]\nscene = false"))
    cli("run", off, "--stop-time", 3, "--out", tmp_path / "off.mcap")
    assert "/scene" not in read_log(tmp_path / "off.mcap").topics
    part = tmp_path / "part.toml"
    part.write_text(text + "\n[log.scene]\ncss = \"\"\n")
    cli("run", part, "--stop-time", 3, "--out", tmp_path / "part.mcap")
    entities = read_log(tmp_path / "part.mcap").topics["/scene"].messages[1]["entities"]
    assert [e["id"] for e in entities] == ["vectors"] and len(entities[0]["arrows"]) == 2
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(text + "\n[log.scene]\nfilter = \"truth\"\n")
    proc = cli("run", wrong, "--stop-time", 3, "--out", tmp_path / "w.mcap", check=False)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "log.scene.filter = 'truth'" in proc.stderr and "sigma_BN_est" in proc.stderr
    assert not (tmp_path / "w.mcap").exists()
    typo = tmp_path / "typo.toml"
    typo.write_text(text.replace("[log]", "[log]\nscene = true"))
    proc = cli("run", typo, "--stop-time", 3, "--out", tmp_path / "t.mcap", check=False)
    assert proc.returncode == 2 and "log.scene" in proc.stderr, proc.stderr


def test_layout_is_shipped_and_reads_the_logged_topics(tmp_path, review_log):
    from cosim.runtime.layout import LAYOUT_FILE, layout_text, message_paths

    assert LAYOUT_FILE.read_text() == layout_text()
    out = tmp_path / "review.json"
    cli("layout", "--out", out)
    layout = json.loads(out.read_text())
    assert layout == json.loads(LAYOUT_FILE.read_text())
    assert cli("layout", "--out", out, check=False).returncode == 2      # exists: --force
    three_d = layout["configById"]["3D!review"]
    assert three_d["followTf"] == "B" and three_d["topics"]["/scene"]["visible"]
    assert three_d["transforms"]["frame:B_est"]["visible"]
    log = read_log(review_log)
    for path in message_paths(layout):
        topic, _, field = path.partition(".")
        assert topic in log.topics, path
        if not field:
            continue
        name, _, index = field.partition("[")
        value = log.topics[topic].messages[-1][name]
        if index:
            assert 0 <= int(index.rstrip("]")) < len(value), path


# --- checkpoints and resume --------------------------------------------------------------------
@pytest.fixture(scope="module")
def checkpointed(tmp_path_factory):
    """paper-attitude-ar for 300 s with a checkpoint every 50 s (review_log: the same without)."""
    path = tmp_path_factory.mktemp("checkpointed") / "cp.mcap"
    cli("run", "paper-attitude-ar", "--stop-time", STOP, "--checkpoint-every", EVERY, "--out", path)
    return path


def test_checkpoints_change_no_message(checkpointed, review_log):
    a, b = run_topics(checkpointed), run_topics(review_log)
    assert a.keys() == b.keys() and all(a[t] == b[t] for t in a)
    log = read_log(checkpointed)
    times = [(x.log_time - log.topics["/filter"].log_times[0]) / 1e9 for x in log.attachments]
    assert times == [float(EVERY * i) for i in range(1, STOP // EVERY + 1)], times
    assert read_log(review_log).attachments == []
    shown = cli("inspect", checkpointed).stdout
    assert f"checkpoints: {STOP // EVERY} (t = {EVERY} .. {STOP} s;" in shown, shown


def test_resume_at_150_equals_the_uninterrupted_run(checkpointed, review_log, tmp_path):
    new = tmp_path / "resumed.mcap"
    proc = cli("resume", checkpointed, "--at", 170, "--out", new)      # the last at or before
    assert "from its checkpoint at t = 150 s (step 150)" in proc.stderr, proc.stderr
    a, b = run_topics(review_log), run_topics(new)
    assert len(b["/filter"]) == STOP + 1
    assert len(raw_topics(new)["/timing"]) == STOP      # wall times: copied, then the new steps'
    assert b["/filter"] == a["/filter"]                      # bit for bit, every message
    assert a.keys() == b.keys() and all(a[t] == b[t] for t in a)
    log = read_log(new)
    assert log.complete and log.metadata["albedo-cosim-resume"]["checkpoint_time_s"] == "150.0"
    assert len(log.attachments) == STOP // EVERY             # copied up to 150, then written
    proc = cli("resume", checkpointed, "--at", 150, "--out", new, check=False)
    assert proc.returncode == 2 and "--force" in proc.stderr, proc.stderr     # the output rule


def test_resume_after_sigkill_equals_the_uninterrupted_run(review_log, tmp_path, foxglove):
    """Killed (SIGKILL) as soon as its first checkpoint is in the file: the log without a summary
    is read by Foxglove's stream reader, and resumed without --at it gives the whole run."""
    out = tmp_path / "killed.mcap"
    partial = out.with_name("killed.partial.mcap")
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "paper-attitude-ar",
                             "--stop-time", str(STOP), "--checkpoint-every", str(EVERY),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < 300:
        if partial.exists() and b"albedo-cosim-checkpoint" in partial.read_bytes():
            break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert not out.exists() and partial.exists(), "the run finished before it was killed"
    killed = read_log(partial)
    steps = len(killed.topics["/filter"].messages)
    assert not killed.complete and killed.attachments and steps < STOP + 1, steps
    seen = foxglove(partial)
    # both readers see the same messages of the cut file; a chunk may end inside a step (chunks
    # close by size), so the cut step's /scene may be after the last whole chunk while its /filter
    # is not (seen once in CI: 53 against 54)
    scenes = len(killed.topics["/scene"].messages)
    assert steps - 1 <= scenes <= steps, (scenes, steps)
    assert not seen["indexed"] and seen["topics"]["/scene"]["count"] == scenes, seen["topics"]
    assert seen["scene_errors"] == [] and len(seen["attachments"]) == len(killed.attachments)
    new = tmp_path / "after_kill.mcap"
    proc = cli("resume", partial, "--out", new)
    last = (killed.attachments[-1].log_time - killed.topics["/filter"].log_times[0]) / 1e9
    assert f"checkpoint at t = {last:g} s" in proc.stderr, proc.stderr
    a, b = run_topics(review_log), run_topics(new)
    assert b["/filter"] == a["/filter"] and all(a[t] == b[t] for t in a)
    print(f"killed after {steps} steps; resumed from t = {last:g} s")


def test_resume_refuses_what_differs(tmp_path):
    """A changed scenario file, a changed FMU, no checkpoint before --at, no checkpoint at all:
    exit 2, one line, nothing written."""
    from cosim.runtime.master import resolve_fmu
    from cosim.runtime.scenario import load

    sc = load("demo")
    fmu = tmp_path / "Orbit.fmu"
    shutil.copyfile(resolve_fmu(sc, "OrbitEnvironment"), fmu)
    text = (Path(__file__).parents[1] / "cosim" / "scenarios" / "demo.toml").read_text()
    scenario = tmp_path / "mine.toml"
    scenario.write_text(text.replace('fmu = "OrbitEnvironment"', 'fmu = "Orbit.fmu"'))
    log = tmp_path / "run.mcap"
    cli("run", scenario, "--stop-time", 20, "--checkpoint-every", 5, "--out", log)

    def refused(*args, words):
        new = tmp_path / "new.mcap"
        proc = cli("resume", log, "--out", new, *args, check=False)
        assert proc.returncode == 2, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert words in proc.stderr, proc.stderr
        assert not new.exists() and not new.with_name("new.partial.mcap").exists()

    refused("--at", 3, words="no checkpoint at or before t = 3 s")
    refused("--stop-time", 10, words="end before the checkpoint's t = 20 s")
    scenario.write_text(scenario.read_text().replace("seed = 1", "seed = 2"))
    refused("--at", 10, words="changed since it wrote the checkpoint")
    scenario.write_text(text.replace('fmu = "OrbitEnvironment"', 'fmu = "Orbit.fmu"'))
    with zipfile.ZipFile(fmu, "a") as z:
        z.writestr("resources/note.txt", "another build")
    refused("--at", 10, words="instance 'orbit': its FMU")
    plain = tmp_path / "plain.mcap"
    cli("run", "demo", "--stop-time", 3, "--out", plain)
    proc = cli("resume", plain, "--out", tmp_path / "p2.mcap", check=False)
    assert proc.returncode == 2 and "holds no readable checkpoint" in proc.stderr
    proc = cli("run", "demo", "--stop-time", 10, "--checkpoint-every", 2.5, "--out",
               tmp_path / "x.mcap", check=False)
    assert proc.returncode == 2 and "whole number" in proc.stderr and \
        not (tmp_path / "x.mcap").exists()


def test_resume_to_a_later_stop_time_equals_the_longer_run(tmp_path):
    short, longer, new = tmp_path / "short.mcap", tmp_path / "long.mcap", tmp_path / "new.mcap"
    cli("run", "demo", "--stop-time", 30, "--checkpoint-every", 10, "--out", short)
    cli("run", "demo", "--stop-time", 50, "--out", longer)
    cli("resume", short, "--stop-time", 50, "--out", new)
    a, b = run_topics(longer), run_topics(new)
    assert len(b["/truth"]) == 51 and all(a[t] == b[t] for t in a)


def test_default_checkpoint_interval():
    from cosim.runtime.checkpoint import auto_every

    assert auto_every(1000.0, 1.0) == 0.0
    assert auto_every(3600.0, 1.0) == 600.0
    assert auto_every(18000.0, 0.7) == pytest.approx(857 * 0.7)   # the nearest whole number of steps


def test_resume_of_an_fmi3_run_equals_the_uninterrupted_run(tmp_path):
    """The FMI 3.0 FMUs' states (fmi3GetFMUState + fmi3SerializeFMUState) resume as well."""
    pytest.importorskip("pythonfmu3")
    cp, plain, new = tmp_path / "cp.mcap", tmp_path / "plain.mcap", tmp_path / "new.mcap"
    run = ("run", "paper-attitude-ar", "--fmi-version", 3, "--stop-time", 40)
    cli(*run, "--checkpoint-every", 20, "--out", cp)
    cli(*run, "--out", plain)
    proc = cli("resume", cp, "--at", 25, "--out", new)
    assert "checkpoint at t = 20 s" in proc.stderr, proc.stderr
    a, b = run_topics(plain), run_topics(new)
    assert len(b["/filter"]) == 41 and a.keys() == b.keys() and all(a[t] == b[t] for t in a)
    versions = read_log(new).metadata["albedo-cosim"]["fmi_versions"]
    assert '"filter": "3.0"' in versions, versions
