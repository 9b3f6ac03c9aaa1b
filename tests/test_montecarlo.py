"""Monte Carlo campaigns on Dask (a local cluster, and a scheduler and worker on loopback), and the
one-command reproduction of the paper (small N)."""

import json
import os
import socket
import subprocess
import sys
import time

import pytest

from conftest import ALBEDO_DATA
from cosim.analysis.montecarlo import CampaignError, nrms_percent, run_campaign, run_one, run_seed

pytest.importorskip("distributed")
SCENARIO = "paper-attitude-ar"


@pytest.fixture(autouse=True)
def env(monkeypatch, tmp_path_factory):
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


def test_seeds_and_nrms():
    assert run_seed(1, 0) == run_seed(1, 0) and run_seed(1, 0) != run_seed(1, 1)
    import numpy as np
    truth = np.array([[0.1, 0.2, 0.3], [0.2, 0.1, 0.0]])
    assert nrms_percent(truth, truth) == 0.0
    assert abs(nrms_percent(truth * 1.01, truth) - 1.0) < 1e-9


def test_local_campaign_same_seed_same_summary_and_resume(tmp_path):
    a = run_campaign(SCENARIO, 3, tmp_path / "a", workers=2, master_seed=5, stop_time=30)
    assert a["ok"] == 3 and a["failed"] == 0
    assert [r["seed"] for r in a["records"]] == [run_seed(5, i) for i in range(3)]
    assert all(r["metrics"]["filter.mean_deg"] > 0 for r in a["records"])
    b = run_campaign(SCENARIO, 3, tmp_path / "b", workers=1, master_seed=5, stop_time=30)
    assert [r["metrics"] for r in b["records"]] == [r["metrics"] for r in a["records"]]
    # resume: the three finished runs are skipped, only the fourth runs
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "a" / "runs").glob("*.json")}
    c = run_campaign(SCENARIO, 4, tmp_path / "a", workers=1, master_seed=5, stop_time=30)
    assert c["ok"] == 4
    for name, stamp in stamps.items():
        assert (tmp_path / "a" / "runs" / name).stat().st_mtime_ns == stamp, name
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert len(summary["records"]) == 4 and "filter.nrms_percent" in summary["mean"]


def test_bad_campaigns_are_refused(tmp_path):
    with pytest.raises(CampaignError, match="at least 1 run"):
        run_campaign(SCENARIO, 0, tmp_path / "x")
    run_campaign(SCENARIO, 1, tmp_path / "y", workers=1, master_seed=1, stop_time=5)
    with pytest.raises(CampaignError, match="holds another campaign"):
        run_campaign(SCENARIO, 1, tmp_path / "y", workers=1, master_seed=2, stop_time=5)
    with pytest.raises(CampaignError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        run_campaign(SCENARIO, 1, tmp_path / "z", scheduler="tcp://127.0.0.1:9", connect_timeout=2)


def crash_on_second_run(scenario_text, scenario_path, seed, overrides, stop_time, mcap_path=None):
    """A task whose worker dies for one seed (it kills its own process)."""
    if seed == run_seed(3, 1):
        os._exit(1)
    return run_one(scenario_text, scenario_path, seed, overrides, stop_time, mcap_path)


def test_a_run_whose_worker_dies_is_reported_failed_and_the_campaign_goes_on(tmp_path):
    import cloudpickle
    import dask

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        summary = run_campaign(SCENARIO, 3, tmp_path / "c", workers=2, master_seed=3,
                               stop_time=10, task=crash_on_second_run)
    status = [r["status"] for r in summary["records"]]
    assert status == ["ok", "failed", "ok"], summary["records"]
    assert "KilledWorker" in summary["records"][1]["error"]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_campaign_on_a_scheduler_and_worker_started_on_loopback(tmp_path):
    port = _free_port()
    dask = os.path.join(os.path.dirname(sys.executable), "dask")
    env = dict(os.environ)
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    worker = None
    try:
        address = f"tcp://127.0.0.1:{port}"
        time.sleep(2.0)
        worker = subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                   "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        summary = run_campaign(SCENARIO, 2, tmp_path / "remote", scheduler=address,
                               master_seed=5, stop_time=30, connect_timeout=20)
        local = run_campaign(SCENARIO, 2, tmp_path / "local", workers=1, master_seed=5,
                             stop_time=30)
        assert summary["ok"] == 2
        assert [r["metrics"] for r in summary["records"]] == [r["metrics"] for r in local["records"]]
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()


def test_cli_montecarlo(tmp_path):
    run = subprocess.run([sys.executable, "-m", "cosim.cli", "montecarlo", SCENARIO, "--runs",
                          "2", "--workers", "2", "--stop-time", "20", "--seed", "4", "--mcap",
                          "--out", str(tmp_path / "cli")], capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr
    assert "2 of 2 runs ok" in run.stdout and "mean filter.mean_deg" in run.stdout
    assert len(list((tmp_path / "cli" / "runs").glob("*.mcap"))) == 2


def test_reproduce_writes_the_report_figures_and_tables(tmp_path):
    import csv

    from needs_data import require_albedo_data
    require_albedo_data()                  # the paper's reproduction: failed in CI without it

    out = tmp_path / "paper"
    run = subprocess.run([sys.executable, "-m", "cosim.cli", "reproduce", "--out", str(out),
                          "--runs", "1", "--seeds", "1", "--orbits", "0.2"],
                         capture_output=True, text=True, timeout=1200)
    assert run.returncode == 0, run.stderr
    report = (out / "report.md").read_text()
    for needle in ("Table 6", "NRMS", "Assumptions", "Where and why", "Ref 2",
                   "Real photodiodes: calibration in flight"):
        assert needle in report, needle
    pngs = sorted(p.name for p in out.glob("fig*.png"))
    for prefix in ("fig14", "fig15", "fig17", "fig18", "fig20a", "fig20b", "fig21a", "fig21b",
                   "fig21c", "fig_calibration"):
        assert any(name.startswith(prefix) for name in pngs), (prefix, pngs)
    for png in out.glob("fig*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    for name in ("table4", "table5", "table6"):
        data = json.loads((out / f"{name}.json").read_text())
        with open(out / f"{name}.csv") as f:
            rows = list(csv.reader(f))
        assert data and len(rows) > 1 and len({len(r) for r in rows}) == 1, name
    table6 = json.loads((out / "table6.json").read_text())
    assert table6["tam_css model4 ekf photodiodes"]["nrms_percent"] > 0
    assert table6["tam none ekf photodiodes"]["nrms_percent"] > 0            # the baseline
    # the report's explanations carry this run's numbers, not fixed ones
    table5 = json.loads((out / "table5.json").read_text())
    for case in ("tam none ekf photodiodes", "tam_css exact svd vector",
                 "tam_css model4 svd photodiodes"):
        assert f"{table5[case]['mean_deg']:.2f}" in report, case


def test_reproduce_log_names_are_the_same_in_every_process():
    """Log names come from a digest of the overrides, not from hash(), which Python salts per
    process."""
    code = ("from cosim.analysis.tables import _log_name; "
            "print(_log_name('paper-attitude-ar', 1, ['filter.method=\"svd\"']))")
    names = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, env=dict(os.environ, PYTHONHASHSEED=str(seed))
                            ).stdout.strip() for seed in (1, 2, 3)}
    assert len(names) == 1 and next(iter(names)).startswith("paper-attitude-ar_seed1_"), names


def test_campaigns_of_one_scenario_with_other_overrides_have_other_run_keys(tmp_path):
    """reproduce submits Table 6's campaigns together: their runs' Dask keys must differ where
    only the overrides do (the scenario text is the same), or Dask would run one task for both."""
    from cosim.analysis.montecarlo import Campaign

    a = Campaign("paper-attitude-model4", 2, tmp_path / "a", master_seed=1,
                 overrides=['filter.method="svd"'])
    b = Campaign("paper-attitude-model4", 2, tmp_path / "b", master_seed=1,
                 overrides=['filter.method="ekf"'])
    c = Campaign("paper-attitude-model4", 2, tmp_path / "c", master_seed=1,
                 overrides=['filter.method="svd"'])
    assert a.sc.text == b.sc.text and a.key != b.key and a.key == c.key, (a.key, b.key, c.key)
