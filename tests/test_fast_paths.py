"""The faster paths of issue 24 give the numbers of the paths they replace: the log reader's own
chunk parsing and orjson against mcap's reader and json, the vectorised attitude error against
the per-sample one, and the bytecode the FMUs carry against their sources."""

import importlib.util
import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.evaluate import attitude_error_many
from cosim.runtime import mcapread
from cosim.runtime.mcaplog import McapLog
from fmus.common.attitude import random_mrp
from fmus.estimators.attitude_filter import attitude_error


def _slow_chunk_records(chunk):
    records = mcapread.breakup_chunk(chunk, validate_crc=True)
    return ([r for r in records if not isinstance(r, mcapread.Message)],
            [(r.channel_id, r.log_time, r.data) for r in records if isinstance(r, mcapread.Message)])


def test_the_reader_gives_what_mcaps_reader_and_json_give(tmp_path, monkeypatch):
    rng = np.random.default_rng(4)
    path = tmp_path / "x.mcap"
    with McapLog(str(path), chunk_size=4096) as log:          # many chunks
        from fmpy.model_description import ModelDescription, ScalarVariable
        md = ModelDescription()
        md.modelName = "M"
        for i in range(3):
            v = ScalarVariable(f"x[{i + 1}]", i)
            v.causality, v.type, v.description = "output", "Real", "[m] x"
            md.modelVariables.append(v)
        groups = log.add_instance("a", md)
        timing = log.add_timing(["a"])
        for k in range(500):
            values = (rng.standard_normal(3) * 10.0 ** rng.integers(-300, 300, 3)).tolist()
            log.write("a", k, {"time": k * 0.1, "x": values})
            timing(k, k * 0.1, [rng.random() * 1e-3], rng.random() * 1e-4)
    assert [key for key, _ in groups] == ["x"]
    fast = mcapread.read_log(path)
    monkeypatch.setattr(mcapread, "_chunk_records", _slow_chunk_records)
    monkeypatch.setattr(mcapread, "_loads", json.loads)
    slow = mcapread.read_log(path)
    assert fast.complete and slow.complete
    assert set(fast.topics) == set(slow.topics) == {"/a", "/timing"}
    for name in slow.topics:
        assert fast.topics[name].log_times == slow.topics[name].log_times, name
        # bit for bit: the texts of the floats
        assert json.dumps(fast.topics[name].messages) == json.dumps(slow.topics[name].messages)
    only = mcapread.read_log(path, keep=lambda topic, schema: topic == "/timing")
    assert set(only.topics) == {"/timing"}


def test_a_damaged_chunk_is_still_found_and_skipped(tmp_path):
    path = tmp_path / "x.mcap"
    with McapLog(str(path), chunk_size=2048) as log:
        write = log.add_timing(["a"])
        for k in range(400):
            write(k, float(k), [1e-4], 2e-5)
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 50] = bytes(b ^ 0x5A for b in data[middle:middle + 50])
    (tmp_path / "d.mcap").write_bytes(bytes(data))
    damaged = mcapread.read_log(tmp_path / "d.mcap")
    assert damaged.damage and 0 < len(damaged.topics["/timing"].messages) < 400, damaged.damage


def test_the_vectorised_attitude_error_is_the_per_sample_one():
    rng = np.random.default_rng(5)
    est = [random_mrp(rng) for _ in range(300)]
    true = [random_mrp(rng) for _ in range(300)]
    # every branch of Shepperd's method, a zero error, errors near 180 deg, shadow sets
    true[:4] = [np.array(v) for v in ([0.9, 0.0, 0.0], [0.0, 0.9, 0.0], [0.0, 0.0, 0.9],
                                      [0.1, 0.0, 0.0])]
    est[:4] = [np.zeros(3)] * 4
    est[4], true[4] = np.array([0.2, -0.1, 0.3]), np.array([0.2, -0.1, 0.3])
    est[5], true[5] = np.zeros(3), np.array([0.0, 0.0, 0.999])
    s = np.array([0.3, 0.4, -0.5])
    est[6], true[6] = s, -s / (s @ s)
    angle, vec = attitude_error_many(np.array(est), np.array(true))
    for k in range(len(est)):
        a, v = attitude_error(est[k], true[k])
        assert abs(angle[k] - a) <= 1e-12 and np.abs(vec[k] - v).max() <= 1e-12, (k, angle[k], a,
                                                                                 vec[k], v)
    assert abs(angle[4]) <= 1e-12 and abs(angle[6]) <= 1e-7 and angle[5] > math.radians(179)


@pytest.fixture(scope="module")
def orbit_fmu(tmp_path_factory):
    from cosim.runtime.build import build_fmu
    return build_fmu("OrbitEnvironment", tmp_path_factory.mktemp("fmu"))


def test_every_module_of_an_fmu_carries_bytecode_checked_against_its_source(orbit_fmu):
    tag = importlib.util.cache_from_source("m.py").split(".")[-2]        # e.g. cpython-311
    with zipfile.ZipFile(orbit_fmu) as z:
        names = set(z.namelist())
        sources = [n for n in names if n.startswith("resources/") and n.endswith(".py")]
        assert len(sources) > 40, len(sources)
        for name in sources:
            folder, _, file = name.rpartition("/")
            pyc = z.read(f"{folder}/__pycache__/{file[:-3]}.{tag}.pyc")
            assert pyc[:4] == importlib.util.MAGIC_NUMBER, name
            flags = int.from_bytes(pyc[4:8], "little")
            assert flags == 0b11, (name, flags)             # hash-based, checked
            assert pyc[8:16] == importlib.util.source_hash(z.read(name)), name


def test_the_lean_writer_writes_the_file_mcaps_writer_writes(tmp_path):
    rng = np.random.default_rng(6)
    rows = [(int(rng.integers(0, 3)), int(t), rng.standard_normal(int(rng.integers(1, 60))).tolist())
            for t in np.sort(rng.integers(0, 10**12, 3000))]
    rows[100] = (rows[100][0], rows[50][1] - 7, rows[100][2])     # a log time out of order
    files = []
    for lean in (True, False):
        path = tmp_path / f"{lean}.mcap"
        with McapLog(str(path), chunk_size=8192) as log:
            assert log.writer._lean                # mcap's internals as this writer knows them
            log.writer._lean = lean
            writers = [log.add_timing([f"i{n}"]) for n in range(3)]
            for channel, t, values in rows:
                writers[channel](t, t * 1e-9, values[:1], values[-1])
            log.metadata("m", {"a": "b"})
        files.append(path.read_bytes())
    assert files[0] == files[1], (len(files[0]), len(files[1]))
    log = mcapread.read_log(tmp_path / "True.mcap")
    assert log.complete and sum(len(t.messages) for t in log.topics.values()) == 3000


def test_fmus_of_a_marked_folder_share_one_extraction_kept_between_runs(orbit_fmu, tmp_path):
    import os
    import shutil

    from cosim.runtime.fmi import SHARED_EXTRACTION_MARK, FmuInstance

    plain = FmuInstance(orbit_fmu, "plain")
    folder = plain._dir
    plain.close()
    assert not os.path.exists(folder)                 # an FMU elsewhere: extracted, then removed
    cached = tmp_path / "cache"
    cached.mkdir()
    (cached / SHARED_EXTRACTION_MARK).touch()
    fmu = Path(shutil.copy(orbit_fmu, cached / "OrbitEnvironment.fmu"))
    a, b = FmuInstance(fmu, "a"), FmuInstance(fmu, "b")
    try:
        assert Path(a._dir) == Path(b._dir) == fmu.with_suffix(".unpacked")
        a.initialize(0.0, 10.0)
        a.step(0.0, 1.0)
    finally:
        a.close()
        b.close()
    unpacked = fmu.with_suffix(".unpacked")
    assert (unpacked / "modelDescription.xml").is_file()          # kept for the next run
    marker = unpacked / "resources" / "marker"
    marker.write_text("x")
    os.utime(fmu, ns=(1, 1))                          # another FMU file: extracted afresh
    c = FmuInstance(fmu, "c")
    c.close()
    assert not marker.exists() and (unpacked / "modelDescription.xml").is_file()
    names = sorted(p.name for p in cached.iterdir())
    # the old extraction is set aside (a run elsewhere may still be using it), never removed;
    # the parsed model description of each FMU file is kept beside it (cosim.runtime.fmi.describe)
    assert len([n for n in names if n.startswith(".OrbitEnvironment.description-")]) == 2, names
    assert [n for n in names if not n.startswith((".OrbitEnvironment.unpacked.old.",
                                                  ".OrbitEnvironment.description-"))] == \
        [SHARED_EXTRACTION_MARK, "OrbitEnvironment.fmu", "OrbitEnvironment.unpacked"], names
    assert (cached / next(n for n in names if ".old." in n) / "x" / "resources" / "marker").is_file()


def test_arrays_are_computed_once_then_read_and_a_bad_file_computed_again(tmp_path):
    from fmus.common.arraycache import cached_arrays

    calls = []

    def compute():
        calls.append(1)
        return {"a": np.arange(6.0).reshape(2, 3), "b": np.array([[1, 2, 3]])}

    path = tmp_path / "c" / "x.npz"
    first = cached_arrays(path, compute)
    again = cached_arrays(path, compute)
    assert len(calls) == 1 and all(np.array_equal(first[k], again[k]) for k in first)
    cached_arrays(path, compute, valid=lambda arrays: False)       # refused: computed again
    path.write_bytes(b"PK broken")
    assert np.array_equal(cached_arrays(path, compute)["a"], first["a"]) and len(calls) == 3
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert np.array_equal(cached_arrays(blocker / "x.npz", compute)["b"], first["b"])
    assert len(calls) == 4


def test_the_igrf_synthesis_read_from_disk_is_the_one_built(tmp_path, monkeypatch):
    from fmus.orbit_env import igrf

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    igrf._synthesis_matrix.cache_clear()
    built = igrf.Igrf()
    assert list((tmp_path / "albedo-cosim" / "igrf").glob("synthesis-*.npz"))
    igrf._synthesis_matrix.cache_clear()
    monkeypatch.setattr(igrf, "_build_synthesis", lambda *a: (_ for _ in ()).throw(
        AssertionError("built again")))
    read = igrf.Igrf()
    igrf._synthesis_matrix.cache_clear()
    assert np.array_equal(read._synthesis, built._synthesis)
    assert np.array_equal(read._exps, built._exps) and read._exps.dtype == built._exps.dtype
