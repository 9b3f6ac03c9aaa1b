"""Monte Carlo campaigns on Dask: many seeded runs of one scenario, resumable, with a summary.

Run i has the seed ``run_seed(master_seed, i)``. Each run is one task: it runs the scenario through
the master (its own FMU instances, in the worker's own process) into an MCAP file, computes its
metrics from the log, and the client writes ``runs/run_00012.json`` as soon as it is back, so a
campaign that stops half-way resumes where it was and skips finished runs. ``campaign.json`` pins
what the folder holds (scenario text, overrides, master seed); another campaign in the same
folder is refused. ``summary.json`` lists every run with its seed and metrics, and their means.

Dask: a local cluster of ``workers`` processes (one thread each) by default, or an existing
cluster at ``scheduler`` (``dask scheduler`` / ``dask worker ADDRESS`` on other machines, which
need only this package installed; each worker builds the FMUs into its own cache once). A run
whose worker dies is retried by Dask on another worker (``distributed.scheduler.allowed-failures``
times); if it keeps failing it is reported failed and the campaign goes on.
"""

import contextlib
import hashlib
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ..runtime.scenario import ScenarioError, apply_overrides, load


class CampaignError(ValueError):
    """A campaign cannot start: bad arguments, an unreachable scheduler, a folder in use."""


# Dask configuration of the local cluster's workers: a run is seconds of pure Python in the task
# thread, and Dask's statistical profiler (a thread that samples it every 10 ms under the GIL) and
# its 20 ms event-loop tick only take CPU from it. For a cluster of your own, put the same keys
# in the workers' Dask configuration.
QUIET_WORKERS = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "100ms"}


def local_cluster(workers):
    """A ``distributed.LocalCluster`` of ``workers`` processes of one thread each, no dashboard,
    configured with QUIET_WORKERS (the nannies hand the configuration to their workers)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(QUIET_WORKERS):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address=None)


def run_seed(master_seed, index):
    """Seed of run ``index`` of a campaign with ``master_seed`` (stable across machines)."""
    state = np.random.SeedSequence([int(master_seed), int(index)]).generate_state(1, np.uint32)
    return int(state[0] & 0x7FFFFFFF)


def nrms_percent(estimate, truth):
    """NRMS [%] of an estimated MRP series against the truth: 100 sqrt(sum |s_est - s|^2 / sum |s|^2)
    over the samples, with each estimate taken in the MRP set (or shadow set) closest to the truth."""
    est = np.asarray(estimate, dtype=float).copy()
    tru = np.asarray(truth, dtype=float)
    norms = np.sum(tru * tru, axis=1)
    shadow = -tru / np.maximum(norms, 1e-300)[:, None]
    use = np.sum((est - shadow) ** 2, axis=1) < np.sum((est - tru) ** 2, axis=1)
    ref = np.where(use[:, None], shadow, tru)
    return float(100.0 * math.sqrt(np.sum((est - ref) ** 2) / np.sum(ref * ref)))


def run_metrics(log, until):
    """Metrics of one run from its log: per attitude filter the mean error [deg], its NRMS [%] and
    the part about the sun line; per albedo estimator the RMS error [A]."""
    from .evaluate import albedo_errors, attitude_errors

    models = {name[1:]: t.schema_name.split(".")[-1] for name, t in log.topics.items()}
    truth = next((n for n, m in models.items() if m == "AttitudeTruth"), None)
    css = next((n for n, m in models.items() if m == "CssAlbedo"), None)
    out = {}
    for name, model in models.items():
        if model == "AttitudeFilter" and truth:
            e = attitude_errors(log, name, truth, css, until=until)
            est, tru = log.instance(name), log.instance(truth)
            keep = tru["time"] <= until + 1e-9
            out[f"{name}.mean_deg"] = e["mean_deg"]
            out[f"{name}.nrms_percent"] = nrms_percent(est["sigma_BN_est"][keep], tru["sigma_BN"][keep])
            if "sun_line_mean_deg" in e:
                out[f"{name}.sun_line_mean_deg"] = e["sun_line_mean_deg"]
        elif model == "ArAlbedoEstimator" and css:
            err = albedo_errors(log, css, [f"{name}.albedo_est_B"], until)
            out[f"{name}.albedo_rms"] = err[f"{name}.albedo_est_B"]["rms_norm"]
    return out


def run_one(scenario_text, scenario_path, seed, overrides, stop_time, mcap_path=None):
    """One run (a Dask task): returns {"seed", "metrics", "seconds", "host", "pid"}."""
    import socket

    from ..runtime.master import run
    from ..runtime.mcapread import read_log
    from .evaluate import summary_topics

    start = time.perf_counter()
    path = Path(scenario_path)
    if not path.is_file() or path.read_text() != scenario_text:
        # a worker on another machine: the scenario travels as text (relative FMU paths in it
        # then refer to that worker's current folder)
        with tempfile.TemporaryDirectory(prefix="albedo_cosim_scenario_") as folder:
            copy = Path(folder) / "scenario.toml"
            copy.write_text(scenario_text)
            sc = load(copy, seed=seed, stop_time=stop_time)
    else:
        sc = load(path, seed=seed, stop_time=stop_time)
    sc = apply_overrides(sc, list(overrides))
    if mcap_path is None:
        # no log kept: no file written either, only the topics the metrics read, in memory
        # (master.run with keep and no path; they are the messages a log would hold)
        sc.scene = False
    elif os.path.exists(mcap_path):
        os.unlink(mcap_path)
    # the metrics from the message bytes of the run (master.run's keep), not read back
    summary = run(sc, mcap_path, say=lambda line: None, keep=summary_topics)
    metrics = run_metrics(summary.log if summary.log is not None else
                          read_log(mcap_path, keep=summary_topics), sc.stop_time)
    return {"seed": seed, "metrics": metrics, "seconds": time.perf_counter() - start,
            "host": socket.gethostname(), "pid": os.getpid()}


def _identity(scenario, overrides, master_seed, stop_time):
    return {"scenario": scenario.name, "scenario_sha256": hashlib.sha256(scenario.text.encode()).hexdigest(),
            "overrides": list(overrides), "master_seed": int(master_seed),
            "stop_time": float(stop_time)}


def _write_json(path, data):
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    tmp.replace(path)


def run_campaign(scenario, runs, out_dir, workers=2, scheduler=None, master_seed=0,
                 overrides=(), stop_time=None, keep_mcap=False, progress=None, task=run_one,
                 connect_timeout=10.0, client=None, force=False):
    """Run (or resume) a campaign; returns the summary dict (also in ``out_dir/summary.json``).

    ``client``: an existing ``distributed.Client`` to use (then ``workers``/``scheduler`` are not).
    Everything is checked before the folder is touched (the scenario, the overrides, against the
    FMUs); a folder holding this campaign is resumed, one holding anything else is refused unless
    ``force`` (then another campaign's files are removed first).
    """
    _check_runs(runs)
    if scheduler is None and (not isinstance(workers, int) or workers < 1):
        raise CampaignError(f"--workers {workers!r}: at least 1 worker")
    campaign = Campaign(scenario, runs, out_dir, master_seed=master_seed, overrides=overrides,
                        stop_time=stop_time, keep_mcap=keep_mcap, task=task, force=force)
    with campaign:
        if campaign.todo():
            with _dask_client(client, scheduler, workers, connect_timeout) as dask_client:
                futures = campaign.submit(dask_client)
                from distributed import as_completed
                for future in as_completed(futures):
                    campaign.record(future)
                    if progress is not None:
                        progress(campaign.finished, runs)
        return campaign.summarise()


def _check_runs(runs):
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise CampaignError(f"--runs {runs!r}: a campaign needs at least 1 run")


class Campaign:
    """One campaign in its folder, for a caller that collects its runs among other work
    (``reproduce``): checked when made; ``with campaign:`` holds the folder (claimed, resumed);
    ``submit(client, priority)`` submits the runs not done yet and returns their futures;
    ``record(future)`` writes a finished run's record (ok, or failed with its error) at once;
    ``summarise()`` writes and returns the summary. A folder that a fresh campaign claimed and no
    run wrote into is left as it was when the ``with`` ends on an error."""

    def __init__(self, scenario, runs, out_dir, master_seed=0, overrides=(), stop_time=None,
                 keep_mcap=False, task=run_one, force=False):
        from ..runtime.master import check
        from ..runtime.outputs import OutputFolder

        _check_runs(runs)
        self.sc = apply_overrides(load(scenario, stop_time=stop_time), list(overrides))
        check(self.sc)                        # a bad --set is refused here, not in every run
        self.identity = _identity(self.sc, overrides, master_seed, self.sc.stop_time)
        # the runs' Dask keys: of the whole identity (campaigns of one scenario with other
        # overrides have the same scenario text), unique among campaigns submitted together
        self.key = hashlib.sha256(json.dumps(self.identity, sort_keys=True).encode()).hexdigest()[:12]
        self.out, self.runs, self.master_seed = Path(out_dir), runs, master_seed
        self.overrides, self.keep_mcap, self.task, self.force = list(overrides), keep_mcap, task, force
        if not force and (self.out / "campaign.json").is_file():
            _claim(self.out, self.identity, write=False)     # another campaign: say which
        self._folder = OutputFolder(out_dir, force=force, reuse=lambda p: _holds(p, self.identity))
        self.done, self.failed, self.futures, self.fresh = {}, {}, {}, False

    def __enter__(self):
        self._folder.__enter__()
        try:
            out = self.out
            if self.force and not _holds(out, self.identity):
                _clear(out)
            self.fresh = not (out / "campaign.json").exists()
            (out / "runs").mkdir(parents=True, exist_ok=True)
            _claim(out, self.identity)
            self.done = _finished_runs(out, self.runs)
        except BaseException:
            self._folder.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, kind, value, tb):
        try:
            if kind is not None and self.fresh and not any((self.out / "runs").iterdir()):
                _clear(self.out)              # nothing ran: leave no campaign behind
        finally:
            self._folder.__exit__(kind, value, tb)
        return False

    @property
    def finished(self):
        return len(self.done) + len(self.failed)

    def todo(self):
        return [i for i in range(self.runs) if i not in self.done]

    def submit(self, client, priority=0):
        """Submit the runs not done yet; {future: (index, seed)} (also kept in ``futures``)."""
        for i in self.todo():
            seed = run_seed(self.master_seed, i)
            mcap = (str((self.out / "runs" / f"run_{i:05d}.mcap").resolve()) if self.keep_mcap
                    else None)
            future = client.submit(
                self.task, self.sc.text, str(self.sc.path), seed, self.overrides, self.sc.stop_time,
                mcap, key=f"run-{self.key}-{i}", pure=False, priority=priority)
            self.futures[future] = (i, seed)
        return dict(self.futures)

    def record(self, future):
        """The run of ``future`` written as soon as it is back (ok, or failed with its error)."""
        i, seed = self.futures.pop(future)
        try:
            record = {"run": i, "status": "ok", **future.result()}
            self.done[i] = record
        except Exception as exc:            # the task raised, or its worker died
            record = {"run": i, "seed": seed, "status": "failed",
                      "error": f"{type(exc).__name__}: {exc}"}
            self.failed[i] = record
        _write_json(self.out / "runs" / f"run_{i:05d}.json", record)

    def summarise(self):
        return _summarise(self.out, self.identity, self.runs, self.done, self.failed)


def _holds(out, identity):
    """True if the folder ``out`` holds the campaign ``identity`` (campaign.json)."""
    try:
        return json.loads((Path(out) / "campaign.json").read_text()) == identity
    except (OSError, ValueError):
        return False


def _clear(out):
    """Remove another campaign's files from ``out`` (--force); other files stay."""
    for name in ("campaign.json", "summary.json"):
        (out / name).unlink(missing_ok=True)
    runs = out / "runs"
    if runs.is_dir():
        for path in list(runs.glob("run_*.json")) + list(runs.glob("run_*.mcap")):
            path.unlink()
        if not any(runs.iterdir()):
            runs.rmdir()


def _claim(out, identity, write=True):
    """Pin the campaign to its folder (campaign.json), or refuse a folder holding another."""
    marker = out / "campaign.json"
    if marker.exists():
        held = json.loads(marker.read_text())
        if held != identity:
            raise CampaignError(f"{out} holds another campaign ({held['scenario']}, master seed "
                                f"{held['master_seed']}, overrides {held['overrides']}); choose "
                                "another --out or pass --force to replace it")
    elif write:
        _write_json(marker, identity)
    return identity


def _finished_runs(out, runs):
    """{index: record} of the runs already done in ``out`` (a resumed campaign skips them)."""
    done = {}
    for i in range(runs):
        path = out / "runs" / f"run_{i:05d}.json"
        if path.exists():
            record = json.loads(path.read_text())
            if record.get("status") == "ok":
                done[i] = record
    return done


@contextlib.contextmanager
def _dask_client(client, scheduler, workers, connect_timeout):
    """The client to use: the one given, one on ``scheduler``, or one on a local cluster; what
    this opened is closed afterwards."""
    from distributed import Client

    if client is not None:
        yield client
        return
    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout=connect_timeout)
            except (OSError, TimeoutError) as exc:
                raise CampaignError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
        else:
            cluster = local_cluster(workers)
            client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _summarise(out, identity, runs, done, failed):
    records = [done.get(i) or failed.get(i) for i in range(runs)]
    ok = [r for r in records if r and r["status"] == "ok"]
    keys = sorted({k for r in ok for k in r["metrics"]})
    means = {k: float(np.mean([r["metrics"][k] for r in ok if k in r["metrics"]])) for k in keys}
    summary = {**identity, "runs": runs, "ok": len(ok), "failed": len(records) - len(ok),
               "mean": means,
               "records": [{"run": r["run"], "seed": r["seed"], "status": r["status"],
                            "metrics": r.get("metrics", {}), "error": r.get("error", "")}
                           for r in records if r]}
    _write_json(out / "summary.json", summary)
    return summary


__all__ = ["run_campaign", "Campaign", "run_one", "run_seed", "local_cluster", "nrms_percent", "CampaignError",
           "ScenarioError"]
