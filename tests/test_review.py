"""Reviewing a run: /scene and the attitude error read by Foxglove's own libraries, the layout."""

import fcntl
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ALBEDO_DATA
from cosim.runtime.mcapread import read_log, scan_log

HERE = Path(__file__).resolve().parent
CHECKER = HERE / "node" / "foxglove_check.mjs"
#: Foxglove's libraries, pinned: the MCAP reader, its decompressors, the published schemas
NODE_PACKAGES = ("@mcap/core@2.2.2", "@mcap/support@1.1.0", "@foxglove/schemas@2.1.0",
                 "ajv@8.20.0")
STOP = 300


@pytest.fixture(autouse=True)
def environment(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    if ALBEDO_DATA.is_dir():
        monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))


def cli(*args, check=True, env=None):
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=900)
    if check and proc.returncode != 0:
        raise AssertionError(f"albedo-cosim {' '.join(map(str, args))}: exit {proc.returncode}\n"
                             f"{proc.stderr[-3000:]}")
    return proc


def raw_topics(path):
    """{topic: [(log time, message bytes)]} of a log, as written."""
    scan = scan_log(path)
    out = {}
    for cid, t, data in scan.messages:
        out.setdefault(scan.channels[cid].topic, []).append((t, data))
    return out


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
