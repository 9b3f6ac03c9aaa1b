"""The reproduction's tables on a Dask cluster (cosim.analysis.pool.OnCluster) give the numbers
of their sequential path (the runs one after the other in this process), on small cases; and a
failed run's error reaches the caller."""

import json

import pytest

from conftest import ALBEDO_DATA

pytest.importorskip("distributed")

from cosim.analysis.calibration_report import calibration_section  # noqa: E402
from cosim.analysis.pool import InProcess, OnCluster  # noqa: E402
from cosim.analysis.tables import table4, table5  # noqa: E402


@pytest.fixture(autouse=True)
def env(monkeypatch, tmp_path_factory):
    from needs_data import require_albedo_data
    require_albedo_data()
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


@pytest.fixture(scope="module")
def pool(tmp_path_factory):
    """A local cluster of two workers, started with the maps' folder and the FMU cache of the
    tests (the workers inherit the environment when they start)."""
    from distributed import Client

    from cosim.analysis.montecarlo import local_cluster

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
        mp.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
        cluster = local_cluster(2)
        client = Client(cluster)
        try:
            yield OnCluster(client)
        finally:
            client.close()
            cluster.close()


CASES = [("tam_css", "model4", "ekf", "photodiodes"), ("css", "ar", "ekf", "vector")]


def test_table5_and_table4_on_the_cluster_equal_the_sequential_tables(pool, tmp_path):
    logs_seq, logs_par = {}, {}
    seq = table5((1,), cases=CASES, keep_dir=str(tmp_path / "seq"), logs=logs_seq)
    pending = table5((1,), cases=CASES, keep_dir=str(tmp_path / "par"), logs=logs_par, pool=pool)
    par = pending.result()
    assert par == seq, (par, seq)
    # the figures' logs come back as paths and are read here: the same messages
    assert set(logs_par) == set(logs_seq) == set(CASES)
    for case in CASES:
        a, b = logs_seq[case].instance("filter"), logs_par[case].instance("filter")
        assert (a["sigma_BN_est"] == b["sigma_BN_est"]).all(), case

    kept_seq, kept_par = [], []
    seq4 = table4((2,), epoch="2018-07-01T00:00:00Z", season=3, logs=kept_seq)
    par4 = table4((2,), epoch="2018-07-01T00:00:00Z", season=3, logs=kept_par, pool=pool).result()
    assert par4 == seq4, (par4, seq4)
    assert len(kept_par) == 1 and (kept_par[0].instance("ar")["albedo_est_B"]
                                   == kept_seq[0].instance("ar")["albedo_est_B"]).all()


def test_calibration_section_on_the_cluster_writes_what_the_sequential_one_writes(pool, tmp_path):
    said = []
    seq_dir, par_dir = tmp_path / "seq", tmp_path / "par"
    seq_dir.mkdir()
    par_dir.mkdir()
    seq = calibration_section(seq_dir, (2,), said.append, stop_time=300)
    pending = calibration_section(par_dir, (2,), said.append, stop_time=300, pool=pool, priority=5)
    assert len(pending.handles) == 4 + 3            # perfect + 3 calibrate modes, 3 AR rows
    par = pending.result()
    assert par == seq
    for name in ("table_miscal.json", "table_miscal_ar.json"):
        assert json.loads((par_dir / name).read_text()) == json.loads((seq_dir / name).read_text())
    assert (par_dir / "fig_calibration.png").read_bytes()[:4] == b"\x89PNG"
    assert said.count("real photodiodes, TAM + CSS EKF: done") == 2


def _fails(x):
    raise RuntimeError(f"run {x} failed on purpose")


def test_a_failed_task_raises_its_error_in_either_pool(pool):
    for where in (InProcess(), pool):
        handles = [where.submit(_fails, 7), where.submit(abs, -3)]
        seen = list(where.as_completed(handles))
        assert len(seen) == 2
        with pytest.raises(RuntimeError, match="run 7 failed on purpose"):
            handles[0].result()
        assert handles[1].result() == 3


def test_campaigns_submitted_together_equal_each_run_alone(pool, tmp_path):
    """Table 6's way in reproduce: campaigns of one scenario with other overrides submitted at
    once, their runs recorded as they come back, against run_campaign one after the other."""
    from cosim.analysis.montecarlo import Campaign, run_campaign

    sets = [['filter.method="svd"'], ['filter.method="ekf"']]
    alone = [run_campaign("paper-attitude-model4", 2, tmp_path / f"alone{k}", master_seed=1,
                          overrides=o, stop_time=30, client=pool.client)
             for k, o in enumerate(sets)]
    campaigns = [Campaign("paper-attitude-model4", 2, tmp_path / f"together{k}", master_seed=1,
                          overrides=o, stop_time=30) for k, o in enumerate(sets)]
    for c in campaigns:
        c.__enter__()
    try:
        owner = {}
        for c in campaigns:
            owner.update({f: c for f in c.submit(pool.client, priority=1)})
        for future in pool.as_completed(owner):
            owner[future].record(future)
        together = [c.summarise() for c in campaigns]
    finally:
        for c in campaigns:
            c.__exit__(None, None, None)
    for a, b in zip(alone, together):
        assert [r["metrics"] for r in a["records"]] == [r["metrics"] for r in b["records"]]
        assert a["mean"] == b["mean"] and b["ok"] == 2
    assert alone[0]["mean"] != alone[1]["mean"]               # the two campaigns differ


def test_table5_keeps_only_the_logs_asked_for_and_reads_them_without_the_scene(tmp_path):
    from cosim.analysis.reproduce import FIGURE_CASES
    from cosim.analysis.tables import TABLE5_CASES
    from cosim.runtime.mcapread import read_log

    assert FIGURE_CASES <= set(TABLE5_CASES) and len(FIGURE_CASES) == 10
    logs = {}
    table5((1,), cases=CASES, keep_dir=str(tmp_path), logs=logs, log_cases={CASES[0]})
    assert set(logs) == {CASES[0]}, sorted(logs)
    assert "/scene" not in logs[CASES[0]].topics
    assert "/filter" in logs[CASES[0]].topics
    # the files keep the review scene: only the analysis leaves it out when it reads them back
    kept = sorted(tmp_path.glob("*.mcap"))
    assert len(kept) == 2, kept
    assert all("/scene" in read_log(path).topics for path in kept)
