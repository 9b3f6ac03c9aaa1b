"""The faster scene and start-up of issue 24 write what the plain paths wrote: the scene's parts
encoded once give the bytes of the message encoded whole, ``[log] scene_every`` thins /scene
without changing a message, the kept model descriptions equal the parsed ones. (Speed is measured
by benchmarks/bench_user_run.py and bench_master.py, not here.)"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import orjson
import pytest

from conftest import ALBEDO_DATA
from needs_data import require_albedo_data
from cosim.runtime.mcaplog import _dumps as encode_json, frozen
from cosim.runtime.mcapread import raw_topics
from cosim.runtime.scenario import load

HERE = Path(__file__).resolve().parent
SCENARIO = HERE.parent / "cosim" / "scenarios" / "paper-attitude-ar.toml"
STOP, EVERY = 20, 5


@pytest.fixture(scope="module")
def environment(tmp_path_factory):
    env = dict(os.environ, ALBEDO_COSIM_FMU_CACHE=str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    if ALBEDO_DATA.is_dir():
        env["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    return env


def cli(env, *args):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=600)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, environment):
    """(every step, every EVERY-th step): the raw messages of two runs of paper-attitude-ar."""
    folder = tmp_path_factory.mktemp("scene_speed")
    thin = folder / "thin.toml"
    thin.write_text(SCENARIO.read_text().replace("[log]\n", f"[log]\nscene_every = {EVERY}\n", 1))
    out = []
    for name, scenario in (("every", "paper-attitude-ar"), ("thin", thin)):
        proc = cli(environment, "run", scenario, "--stop-time", STOP, "--out", folder / f"{name}.mcap")
        assert proc.returncode == 0, proc.stderr[-3000:]
        out.append(raw_topics(folder / f"{name}.mcap"))
    return out


def test_frozen_parts_encode_as_the_whole_object():
    part = {"pose": {"position": {"x": 0.1, "y": -2.5e-17, "z": 1e300},
                     "orientation": {"x": 1 / 3, "y": 0.0, "z": math.pi, "w": -0.0}},
            "size": [1.0, 2.0, 3.0], "label": "CSS \"1\" \u00e9", "nan": float("nan")}
    whole = {"entities": [dict(part, color={"r": 0.5}), {"n": 1}]}
    with_frozen = {"entities": [dict({k: frozen(v) for k, v in part.items()}, color={"r": 0.5}),
                                {"n": 1}]}
    assert encode_json(with_frozen) == encode_json(whole), (encode_json(with_frozen),
                                                            encode_json(whole))


def test_every_scene_message_is_the_encoding_of_its_content(runs):
    """The logged bytes of each /scene message are those of its content encoded whole
    (orjson gives every double its shortest text, which reads back to the same double)."""
    every, _ = runs
    messages = every["/scene"]
    assert len(messages) == STOP + 1, len(messages)
    for log_time, data in messages:
        assert orjson.dumps(json.loads(data)) == data, log_time
        entities = json.loads(data)["entities"]
        assert [e["id"] for e in entities] == ["vectors", "css_fov"], [e["id"] for e in entities]
        assert len(entities[1]["cylinders"]) == 24 and len(entities[1]["texts"]) == 25


def test_scene_every_thins_the_scene_only(runs):
    every, thin = runs
    assert thin["/scene"] == every["/scene"][::EVERY], \
        ([t for t, _ in thin["/scene"]], [t for t, _ in every["/scene"]][::EVERY])
    assert len(thin["/scene"]) == STOP // EVERY + 1
    for topic in set(every) - {"/scene", "/timing"}:
        assert thin[topic] == every[topic], topic        # the attitude error at every step too


def test_scene_every_must_be_a_whole_number_of_steps(tmp_path, environment):
    for bad in ("0", "2.5", "\"10\""):
        scenario = tmp_path / "bad.toml"
        scenario.write_text(SCENARIO.read_text().replace("[log]\n", f"[log]\nscene_every = {bad}\n", 1))
        proc = cli(environment, "run", scenario, "--stop-time", 3, "--out", tmp_path / "x.mcap")
        assert proc.returncode == 2, (bad, proc.returncode, proc.stderr[-2000:])
        assert "log.scene_every" in proc.stderr and "whole number of steps" in proc.stderr, \
            proc.stderr
        assert not (tmp_path / "x.mcap").exists()


def test_scene_every_is_part_of_the_scenario_as_run():
    from cosim.runtime.checkpoint import scenario_as_run

    class Master:                   # the fields scenario_as_run reads
        stepping, instances = "gauss-seidel", {}

    wiring = {"order": [], "delayed": []}
    Master.scenario = load("paper-attitude-ar")
    plain = scenario_as_run(Master, {}, wiring)
    assert "scene_every" not in plain               # the digests of earlier runs unchanged
    Master.scenario.scene_every = 10
    assert scenario_as_run(Master, {}, wiring)["scene_every"] == 10


def test_the_kept_model_description_is_the_parsed_one(tmp_path, fmu_dir):
    import shutil

    from fmpy import read_model_description

    from cosim.runtime.fmi import SHARED_EXTRACTION_MARK, describe

    plain = Path(shutil.copy(fmu_dir / "CssAlbedo.fmu", tmp_path / "CssAlbedo.fmu"))
    describe(plain)
    assert not list(tmp_path.glob(".*.pickle"))           # only in a marked (cache) folder
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / SHARED_EXTRACTION_MARK).touch()
    fmu = Path(shutil.copy(plain, cache / "CssAlbedo.fmu"))
    first, second = describe(fmu), describe(fmu)
    kept = list(cache.glob(".CssAlbedo.description-*.pickle"))
    assert len(kept) == 1, kept
    parsed = read_model_description(str(fmu))

    def summary(md):
        return (md.guid, md.fmiVersion, md.coSimulation.modelIdentifier,
                [(v.name, v.valueReference, v.causality, v.variability, v.type, v.start,
                  v.description, v.unit) for v in md.modelVariables])
    assert summary(first) == summary(second) == summary(parsed)
    assert first is not second                            # a fresh object for each caller
    kept[0].write_bytes(b"not a pickle")                  # damaged: parsed again, rewritten
    assert summary(describe(fmu)) == summary(parsed)
    os.utime(fmu, ns=(1, 1))                              # another FMU file: another name
    describe(fmu)
    assert len(list(cache.glob(".CssAlbedo.description-*.pickle"))) == 2


def test_the_kept_summary_topics_are_what_the_log_reads_back(tmp_path, environment, monkeypatch):
    """master.run's ``keep``: the summary's LogData (from the bytes written) equals read_log of the
    finished file with the same ``keep``, message for message; without ``keep`` there is none."""
    from cosim.analysis.evaluate import summary_lines, summary_topics
    from cosim.runtime.master import run
    from cosim.runtime.mcapread import read_log

    for key in ("ALBEDO_COSIM_DATA", "ALBEDO_COSIM_FMU_CACHE"):
        if key in environment:
            monkeypatch.setenv(key, environment[key])
    sc = load("paper-attitude-miscal", stop_time=12.0)
    summary = run(sc, tmp_path / "kept.mcap", say=lambda line: None, keep=summary_topics)
    kept, read = summary.log, read_log(summary.path, keep=summary_topics)
    assert kept.complete and read.complete and kept.path == read.path
    assert sorted(kept.topics) == sorted(read.topics) == ["/css", "/filter", "/model4", "/truth"], \
        sorted(kept.topics)
    for name, topic in read.topics.items():
        mine = kept.topics[name]
        assert (mine.schema_name, mine.schema) == (topic.schema_name, topic.schema), name
        assert mine.log_times == topic.log_times and len(mine.messages) == 13, name
        assert orjson.dumps(mine.messages) == orjson.dumps(topic.messages), name
    assert kept.metadata == read.metadata and "albedo-cosim" in kept.metadata
    assert summary_lines(kept) == summary_lines(read) and len(summary_lines(kept)) == 2
    plain = run(load("paper-attitude-ar", stop_time=2.0), tmp_path / "plain.mcap",
                say=lambda line: None)
    assert plain.log is None


def test_a_run_without_a_file_keeps_the_same_messages(tmp_path, environment, monkeypatch):
    """master.run(scenario, None, keep=...): nothing written, the kept topics' messages those of
    the same run with a file (a campaign's run_one uses it when no log is kept), and the same
    metrics."""
    from cosim.analysis.evaluate import summary_topics
    from cosim.analysis.montecarlo import run_metrics, run_one
    from cosim.runtime.master import run

    for key in ("ALBEDO_COSIM_DATA", "ALBEDO_COSIM_FMU_CACHE"):
        if key in environment:
            monkeypatch.setenv(key, environment[key])
    monkeypatch.chdir(tmp_path)
    filed = run(load("paper-attitude-ar", seed=3, stop_time=15.0), tmp_path / "filed.mcap",
                say=lambda line: None, keep=summary_topics).log
    memory = run(load("paper-attitude-ar", seed=3, stop_time=15.0), None,
                 say=lambda line: None, keep=summary_topics).log
    assert sorted(p.name for p in tmp_path.iterdir()) == ["filed.mcap"]
    assert sorted(memory.topics) == sorted(filed.topics) == ["/ar", "/css", "/filter", "/truth"]
    for name, topic in filed.topics.items():
        assert memory.topics[name].log_times == topic.log_times, name
        assert orjson.dumps(memory.topics[name].messages) == orjson.dumps(topic.messages), name
    assert run_metrics(memory, 15.0) == run_metrics(filed, 15.0)
    sc = load("paper-attitude-ar")
    kept = run_one(sc.text, str(sc.path), 3, [], 15.0, str(tmp_path / "kept.mcap"))
    unkept = run_one(sc.text, str(sc.path), 3, [], 15.0)
    assert kept["metrics"] == unkept["metrics"] == run_metrics(filed, 15.0), (kept, unkept)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["filed.mcap", "kept.mcap"]


def test_a_process_reads_a_map_file_once_per_version(tmp_path):
    import shutil

    from fmus.css_albedo.core import make_albedo_map

    path = Path(shutil.copy(require_albedo_data() / "Earth_ALB_2018_CERES_Clear_10x10.csv", tmp_path / "m.csv"))
    first = make_albedo_map("map", str(path))
    assert make_albedo_map("map", str(path)) is first           # the worker's next run
    assert first.integrator(6371e3) is make_albedo_map("map", str(path)).integrator(6371e3)
    os.utime(path, ns=(1, 1))                                   # another version of the file
    again = make_albedo_map("map", str(path))
    assert again is not first and (again.albedo == first.albedo).all()
