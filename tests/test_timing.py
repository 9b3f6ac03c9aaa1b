"""The /timing topic of every log and ``albedo-cosim inspect --timing`` (structure and sums; speed
is measured by benchmarks/bench_master.py, not here)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from cosim.runtime.mcaplog import McapLog
from cosim.runtime.mcapread import read_log
from cosim.runtime.scenario import ScenarioError, load

STEPS = 60


@pytest.fixture(scope="module")
def timed_log(tmp_path_factory):
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    from cosim.runtime.master import run

    path = tmp_path_factory.mktemp("timing") / "ar.mcap"
    summary = run(load("paper-attitude-ar", stop_time=float(STEPS)), path, say=lambda line: None)
    return path, summary, read_log(path)


def test_one_timing_message_a_step_with_every_instance_and_the_master(timed_log):
    path, summary, data = timed_log
    topic = data.topics["/timing"]
    assert len(topic.messages) == STEPS, len(topic.messages)
    assert list(topic.messages[0]) == ["time", *summary.order, "master"], list(topic.messages[0])
    # the same log times as the instances' messages of steps 1 .. STEPS
    assert topic.log_times == data.topics["/orbit"].log_times[1:], (topic.log_times[:3],
                                                                   data.topics["/orbit"].log_times[:3])
    assert [m["time"] for m in topic.messages] == [float(k) for k in range(1, STEPS + 1)]
    values = np.array([[m[n] for n in [*summary.order, "master"]] for m in topic.messages])
    assert (values >= 0).all(), values.min(axis=0)
    assert set(topic.schema["properties"]) == {"time", *summary.order, "master"}
    assert all(p["description"].startswith("[s] ") for p in topic.schema["properties"].values())


def test_every_instance_takes_a_part_of_the_loop_and_the_rows_add_up_to_it(timed_log):
    # how large a part is a speed result (benchmarks/bench_user_run.py prints it); a bound here
    # failed on a loaded CI machine (one slow master step: instances 0.061 s of a 0.325 s loop)
    _, summary, data = timed_log
    messages = data.topics["/timing"].messages
    per_instance = {n: sum(m[n] for m in messages) for n in summary.order}
    assert all(t > 0 for t in per_instance.values()), per_instance
    instances = sum(per_instance.values())
    rows = sum(m[n] for m in messages for n in [*summary.order, "master"])
    assert instances < summary.loop_seconds, (instances, summary.loop_seconds)
    # the steps' wall times tile the loop (all but the last /timing write and the loop's exit)
    assert 0.9 * summary.loop_seconds <= rows <= summary.loop_seconds, (rows, summary.loop_seconds)
    end = data.metadata["albedo-cosim-end"]
    assert float(end["loop_wall_s"]) == summary.loop_seconds
    assert summary.loop_seconds < float(end["wall_s"]) <= summary.seconds, (end, summary.seconds)


def test_inspect_timing_prints_the_table(timed_log):
    path, summary, data = timed_log
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "inspect", "--timing", str(path)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith(f"{path}: {STEPS} steps, stepping loop "), lines[0]
    assert lines[1].split() == ["instance", "mean", "ms", "p50", "ms", "p99", "ms", "total", "s",
                                "share"], lines[1]
    rows = {line.split()[0]: line.split() for line in lines[2:2 + len(summary.order) + 1]}
    assert list(rows) == [*summary.order, "master"], lines
    messages = data.topics["/timing"].messages
    for name, row in rows.items():
        v = np.array([m[name] for m in messages])
        assert float(row[1]) == pytest.approx(v.mean() * 1e3, abs=1e-4), (name, row)
        assert float(row[2]) == pytest.approx(np.median(v) * 1e3, abs=1e-4), (name, row)
        assert float(v.min()) * 1e3 - 1e-4 <= float(row[3]) <= float(v.max()) * 1e3 + 1e-4, row
    shares = [float(row[5].rstrip("%")) for row in rows.values()]
    assert sum(shares) == pytest.approx(100.0, abs=0.1 * len(shares)), shares
    last = lines[2 + len(rows)]
    assert last.startswith("doStep, all"), last
    assert float(last.split()[-1].rstrip("%")) == pytest.approx(sum(shares[:-1]), abs=0.1 * len(shares))


def test_inspect_timing_of_a_log_without_it_says_so(tmp_path):
    path = tmp_path / "bare.mcap"
    with McapLog(str(path)) as log:
        log.metadata("albedo-cosim", {"scenario": ""})
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "inspect", "--timing", str(path)],
                          capture_output=True, text=True)
    assert done.returncode != 0 and "no /timing messages" in done.stderr, done


@pytest.mark.parametrize("name", ["timing", "master", "tf"])
def test_an_instance_named_after_a_topic_or_the_master_is_refused(tmp_path, name):
    path = tmp_path / "s.toml"
    path.write_text(f'stop_time = 2.0\n[instances.{name}]\nfmu = "OrbitEnvironment"\n')
    with pytest.raises(ScenarioError, match=f"instances.{name}: '{name}' is the name of the log's"):
        load(path)
