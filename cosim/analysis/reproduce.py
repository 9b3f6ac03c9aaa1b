"""``albedo-cosim reproduce``: the paper's tables and figures in one command.

Writes into DIR: ``report.md``; ``fig14_altitude.png``, ``fig15_longitude.png`` (Scenario 1),
``fig17_reference_albedo.png``, ``fig18_models_ref1.png``, ``fig18_models_ref2.png``,
``fig20a_tam_css_model4.png``, ``fig20b_tam_css_ar.png``, ``fig21a_css_model4.png``,
``fig21b_css_ar.png``, ``fig21c_css_albedo_in_model.png`` (the CSS-only EKF with the albedo in its
measurement model), ``fig_calibration.png`` (the photodiodes calibrated in flight); ``table4``,
``table5``, ``table6`` as ``.json`` and ``.csv``, ``table_miscal.json`` and
``table_miscal_ar.json`` (real photodiodes); the CSVs of the sweeps; and the Monte Carlo
campaigns under ``montecarlo/``.
"""

import contextlib
import csv
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from . import evaluate

from . import sweeps
from ..runtime.master import run
from ..runtime.mcapread import read_log
from .calibration_report import calibration_section
from .montecarlo import Campaign, local_cluster
from .pool import OnCluster, Pending
from .reference import PAPER_TABLE4, PAPER_TABLE5, PAPER_TABLE6
from .tables import (CORRECTIONS, table4, table5,
                    table5_case_overrides)
from ..runtime.outputs import OutputFolder, replacing
from ..runtime.scenario import load

REFERENCES = {"Ref 1": ("2018-03-01T00:00:00Z", 2), "Ref 2": ("2018-07-01T00:00:00Z", 3)}
METHOD_NAMES = {"svd": "SVD", "svd_ekf": "SVD-aided EKF", "ekf": "EKF", "mekf": "MEKF"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    """A figure written under its partial name and renamed into place when complete."""
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=110)


def _write_table(out, name, header, rows, data):
    with replacing(out / f"{name}.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    with replacing(out / f"{name}.json") as tmp:
        tmp.write_text(json.dumps(data, indent=1))


def _albedo_runs(out, seeds, pool, priority):
    """paper-albedo for both references, submitted to ``pool``: a Pending whose result is (Table 4
    norms per row and reference, {reference: its first seed's log, for Fig. 18})."""
    tables, kept = {}, {}
    for ref, (epoch, season) in REFERENCES.items():
        kept[ref] = []
        tables[ref] = table4(seeds, keep_dir=str(out / "logs"), epoch=epoch, season=season,
                             logs=kept[ref], pool=pool, priority=priority)

    def finish(results):
        t4 = {ref: {name: {k: (None if v is None else v[0]) for k, v in row.items()}
                    for name, row in tables[ref].result().items()} for ref in REFERENCES}
        return t4, {ref: logs[0] for ref, logs in kept.items()}

    return Pending([h for t in tables.values() for h in t.handles], finish)


def _computation_times(repeats=200):
    """Table 4's computation-time columns, measured here: the data processing of each model (map
    read and precomputed) and the per-step cost of model + estimation."""
    from fmus.common.attitude import mrp_rotate
    from fmus.css_albedo import AlbedoMap
    from fmus.css_albedo.constellation import Constellation
    from fmus.css_albedo.core import CssAlbedoCore
    from fmus.estimators.ar import AlbedoEstimatorCore
    from fmus.estimators.css_model import predicted_vector

    c = Constellation.default()
    makers = {"Model 1": lambda: AlbedoMap.from_file("Earth_ALB_2018_CERES_All_1x1.csv"),
              "Model 2": lambda: AlbedoMap.from_file("Earth_ALB_2018_CERES_Clear_10x10.csv"),
              "Model 3": lambda: AlbedoMap.lookup_table("clear", 2),
              "Model 4": lambda: AlbedoMap.constant(0.29),
              "Model 5": lambda: AlbedoMap.constant(0.15)}
    r = np.array([6.9e6, 1.0e6, 1.5e6])
    s = np.array([1.2e11, 8e10, 3e10])
    sigma = [0.1, 0.2, 0.3]
    s_N = (s - r) / np.linalg.norm(s - r)
    y = (np.array(predicted_vector(c, mrp_rotate(sigma, s_N))) + 0.1).tolist()
    out = {}
    for name, make in makers.items():
        try:
            t0 = time.perf_counter()
            amap = make()
            core = CssAlbedoCore(c, amap, noise_std=0.0)
            data = time.perf_counter() - t0
        except Exception as exc:                       # a map not at hand
            out[name] = {"data_processing_s": None, "per_step_s": None, "note": str(exc)}
            continue
        kf = AlbedoEstimatorCore(c, mode="model")
        t0 = time.perf_counter()
        for _ in range(repeats):
            m = core.evaluate(r, s, sigma, 1.0, 0.3)["albedo_B"]
            kf.step(y, sigma, s_N, 1.0, 1.496e11, r, albedo_model_B=m)
        out[name] = {"data_processing_s": data, "per_step_s": (time.perf_counter() - t0) / repeats}
    ar = AlbedoEstimatorCore(c)
    t0 = time.perf_counter()
    for _ in range(repeats):
        ar.step(y, sigma, s_N, 1.0, 1.496e11, r)
    out["AR Model"] = {"data_processing_s": 0.0, "per_step_s": (time.perf_counter() - t0) / repeats}
    return out


FIG17_SCENARIO = """
stop_time = {stop}
seed = 1
allow_embedded_map = true
connections = ["orbit.B_N -> truth.B_N", "orbit.r_BN_N -> css.r_BN_N", "orbit.r_SN_N -> css.r_SN_N",
  "orbit.shadow -> css.shadow", "orbit.gmst -> css.gmst", "truth.sigma_BN -> css.sigma_BN"]
[instances.orbit]
fmu = "OrbitEnvironment"
[instances.truth]
fmu = "AttitudeTruth"
parameters = {{ random_attitude_0 = true }}
[instances.css]
fmu = "CssAlbedo"
parameters = {{ albedo_model = "map", albedo_map_file = "Earth_ALB_2018_CERES_Clear_1x1.csv", noise_std = 0.0 }}
"""


def fig17_run(epoch, stop):
    """One reference's curve of Fig. 17 (a task): (time [s], |albedo part of y_css| [A])."""
    folder = Path(tempfile.mkdtemp(prefix="fig17_"))
    try:
        path = folder / "scenario.toml"
        path.write_text(f'epoch_utc = "{epoch}"\n' + FIG17_SCENARIO.format(stop=stop))
        log_path = folder / "reference.mcap"
        run(load(path), log_path, say=lambda line: None)
        css = read_log(log_path).instance("css")
        return css["time"], np.linalg.norm(css["albedo_B"], axis=1)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _fig17(out, orbits, pool, priority):
    """Three orbits of the reference albedo seen by the CSS, for both reference epochs: the runs
    submitted to ``pool``, a Pending whose result() draws the figure."""
    stop = round(orbits * 5940.0)
    handles = [pool.submit(fig17_run, epoch, stop, priority=priority)
               for epoch, _ in REFERENCES.values()]
    return Pending(handles, lambda curves: _fig17_plot(out, curves))


def _fig17_plot(out, curves):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    for (ref, (epoch, _)), (t, albedo) in zip(REFERENCES.items(), curves):
        ax.plot(t, albedo, label=f"{ref} ({epoch[:10]})")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|albedo part of y_css| [A]")
    ax.set_title("Fig. 17: reference albedo on the CSS, CERES 2018 clear sky")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, out / "fig17_reference_albedo.png")
    plt.close(fig)


def _fig18(out, logs):
    plt = _plt()
    for ref, log in logs.items():
        fig, ax = plt.subplots(figsize=(9, 4.5))
        css = log.instance("css")
        keep = css["time"] <= 1000
        ax.plot(css["time"][keep], np.linalg.norm(css["albedo_B"][keep], axis=1), "k", lw=2,
                label="reference")
        for i in range(1, 6):
            m = log.instance(f"model{i}")
            ax.plot(m["time"][keep], np.linalg.norm(m["albedo_B"][keep], axis=1), label=f"Model {i}")
        ar = log.instance("ar")
        ax.plot(ar["time"][keep], np.linalg.norm(ar["albedo_est_B"][keep], axis=1), "--", label="AR")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("|albedo vector| [A]")
        ax.set_title(f"Fig. 18: albedo models against {ref}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
        fig.tight_layout()
        _save(fig, out / f"fig18_models_{ref.replace(' ', '').lower()}.png")
        plt.close(fig)


#: Fig. 20 and 21: name -> (sensors, correction, methods), per photodiode
ATTITUDE_FIGURES = {"fig20a_tam_css_model4": ("tam_css", "model4", ("svd", "svd_ekf", "ekf")),
                    "fig20b_tam_css_ar": ("tam_css", "ar", ("svd", "svd_ekf", "ekf")),
                    "fig21a_css_model4": ("css", "model4", ("ekf",)),
                    "fig21b_css_ar": ("css", "ar", ("ekf",))}

#: the albedo-as-a-signal figure's cases: (case, label, colour)
SIGNAL_FIGURE = (
    (("css", "model4", "ekf", "photodiodes"), "EKF, albedo removed (Model 4)", "tab:orange"),
    (("css", "model4", "ekf", "photodiodes+albedo"), "EKF, albedo in the model", "tab:blue"),
    (("css", "model4", "mekf", "photodiodes+albedo"), "MEKF, albedo in the model", "tab:green"))

#: the Table 5 cases whose logs the figures read (the others' logs stay on disk, unread)
FIGURE_CASES = frozenset(
    [(sensors, correction, method, "photodiodes")
     for sensors, correction, methods in ATTITUDE_FIGURES.values() for method in methods]
    + [case for case, _, _ in SIGNAL_FIGURE])


def _attitude_figures(out, logs, seed):
    """Fig. 20 and 21 from Table 5's logs of one seed (``logs``: {(sensors, correction, method):
    log})."""
    plt = _plt()
    for name, (sensors, correction, methods) in ATTITUDE_FIGURES.items():
        fig, ax = plt.subplots(figsize=(9, 4))
        for method in methods:
            e = evaluate.attitude_errors(logs[(sensors, correction, method, "photodiodes")])
            ax.semilogy(np.arange(len(e["series_deg"])), np.maximum(e["series_deg"], 1e-4),
                        label=f"{METHOD_NAMES[method]} (mean {e['mean_deg']:.2f} deg)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("attitude error [deg]")
        ax.set_title(f"{name.split('_')[0].replace('fig', 'Fig. ')}: {sensors.upper()}, "
                     f"{'AR model' if correction == 'ar' else 'Model 4'}, per photodiode "
                     f"(seed {seed})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        _save(fig, out / f"{name}.png")
        plt.close(fig)


def _albedo_signal_figure(out, logs, seed):
    """Fig. 21 with the albedo as a signal, one seed: the CSS-only filters' error (top) and its
    part about the sun line with the filter's own 3 sigma about it (bottom), with the albedo
    removed (Model 4) and with it in the filter's model (the Table 1 lookup onboard)."""
    plt = _plt()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for case, label, colour in SIGNAL_FIGURE:
        if case not in logs:
            continue
        e = evaluate.attitude_errors(logs[case])
        c = evaluate.consistency(logs[case], until=1000.0)
        t = np.arange(len(e["series_deg"]))
        top.plot(t, e["series_deg"], color=colour, label=f"{label} (mean {e['mean_deg']:.2f} deg)")
        bottom.plot(t, c["sun_line_deg"][:t.size], color=colour,
                    label=f"{label} (mean |.| {e['sun_line_mean_deg']:.2f} deg)")
        bound = 3.0 * c["sun_line_std_deg"][:t.size]
        bottom.plot(t, bound, color=colour, ls=":", lw=1)
        bottom.plot(t, -bound, color=colour, ls=":", lw=1)
    top.set_ylabel("attitude error [deg]")
    top.set_title(f"CSS-only attitude: the albedo as a signal (seed {seed})")
    bottom.set_ylabel("about the sun line [deg]")
    bottom.set_xlabel("time [s]")
    bottom.set_ylim(-8.0, 8.0)
    bottom.text(0.01, 0.93, "dotted: each filter's own +/- 3 sigma", transform=bottom.transAxes,
                fontsize=8)
    for ax, where in ((top, "upper right"), (bottom, "lower right")):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc=where)
    fig.tight_layout()
    _save(fig, out / "fig21c_css_albedo_in_model.png")
    plt.close(fig)


#: Table 6's campaigns: the paper's rows on both CSS paths, and gyro + magnetometer alone
TABLE6_CASES = [("tam", "none", "ekf", "photodiodes")] + [
    (sensors, correction, method, path) for path in ("photodiodes", "vector")
    for sensors, method in PAPER_TABLE6 for correction in ("model4", "ar")]


def _table6(out, runs, client, stack, force=False, priority=0):
    """Table 6's campaigns, each held in its folder by ``stack`` (an ExitStack) and its runs not
    done yet submitted to ``client``: {case: Campaign}."""
    campaigns = {}
    for case in TABLE6_CASES:
        campaign = Campaign(CORRECTIONS[case[1]][0], runs, out / "montecarlo" / "_".join(case),
                            master_seed=1, overrides=table5_case_overrides(case), force=force)
        campaigns[case] = stack.enter_context(campaign)
        campaign.submit(client, priority=priority)
    return campaigns


def _table6_row(summary):
    return {"nrms_percent": summary["mean"].get("filter.nrms_percent"),
            "mean_deg": summary["mean"].get("filter.mean_deg"),
            "runs": summary["ok"], "failed": summary["failed"]}


#: the public maps a reproduction needs: the reference (clear sky 1x1), Model 1 (all sky 1x1),
#: Model 2 (clear sky 10x10); Scenario 1 uses the two 1x1 maps
REQUIRED_MAPS = ("Earth_ALB_2018_CERES_Clear_1x1.csv", "Earth_ALB_2018_CERES_All_1x1.csv",
                 "Earth_ALB_2018_CERES_Clear_10x10.csv")


class ReproduceError(ValueError):
    """A reproduction cannot start; the message says what to do."""


def require_maps(say=print, names=REQUIRED_MAPS, what="the reproduction"):
    """Every map of ``names`` (default REQUIRED_MAPS) at hand: found, or fetched with its pinned
    checksum; else a ReproduceError with the exact command to run. A reproduction (or a script
    that measures the paper's numbers, ``what``) never falls back to the embedded Table 1 map
    (its zonal albedo would make Models 1-3 exact, Fig. 15 flat, and the onboard lookup model
    the truth)."""
    from fmus.css_albedo.data import DataError, fetch

    missing = []
    for name in names:
        try:
            fetch(name, timeout=30.0)            # found locally, or downloaded and verified
        except DataError as exc:
            missing.append((name, exc))
    if missing:
        absent = " ".join(name for name, _ in missing)
        raise ReproduceError(f"{what} needs the CERES maps {absent} ({missing[0][1]}); "
                             f"run 'albedo-cosim data fetch {absent}' or set ALBEDO_COSIM_DATA to "
                             "a folder that holds them")
    say(f"maps: {', '.join(names)} at hand")


#: the map the paper's attitude scenarios give the truth's CSS
REFERENCE_MAP = "Earth_ALB_2018_CERES_Clear_1x1.csv"


def maps_or_exit(script, names=(REFERENCE_MAP,)):
    """For a script that measures the paper's numbers: :func:`require_maps` of ``names``, or
    the reason on stderr and exit status 2 (the scenarios would otherwise run on the embedded
    map, with only a note in their logs, and the numbers would be the wrong model's)."""
    import sys

    try:
        require_maps(say=lambda line: None, names=tuple(names), what=script)
    except ReproduceError as exc:
        print(exc, file=sys.stderr)
        raise SystemExit(2) from None


def reproduce(out_dir, runs=100, seeds=(1, 2, 3), workers=2, orbits=3.0, say=print, force=False):
    """Run everything and write the report; returns the path of report.md. ``out_dir`` must be
    new or empty unless ``force`` (then files of the same names are replaced, and the Monte Carlo
    campaigns resume); it is locked while the reproduction writes into it."""
    folder = OutputFolder(out_dir, force=force)
    folder.check()
    require_maps(say)
    with folder:
        return _reproduce(Path(out_dir), runs, seeds, workers, orbits, say, force)


#: the order in which the workers take the runs (higher first): the longest first, so that the
#: short Monte Carlo runs fill the workers at the end
PRIORITY = {"real photodiodes": 40, "Fig. 17": 30, "albedo scenario": 20,
            "attitude scenarios": 10, "Monte Carlo": 0}


def _reproduce(out, runs, seeds, workers, orbits, say, force):
    """Table 4's computation times measured first, alone; then one local cluster of ``workers``
    for every run of the reproduction, all submitted at the start (longest first), while this
    process computes Scenario 1, collects, draws the figures and writes the report."""
    from distributed import Client

    (out / "logs").mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    timings = {}
    t0 = time.perf_counter()
    cost = _computation_times()          # per-step times: before the workers take the cores
    timings["Table 4's computation times"] = time.perf_counter() - t0
    cluster = local_cluster(workers)
    client = Client(cluster)
    try:
        with contextlib.ExitStack() as stack:
            return _on_cluster(out, runs, seeds, orbits, say, force, client, stack, started,
                               timings, cost)
    finally:
        client.close()
        cluster.close()


def _on_cluster(out, runs, seeds, orbits, say, force, client, stack, started, timings, cost):
    pool = OnCluster(client)
    client.get_task_stream(count=0)     # the scheduler records each task's compute from now on
    cpu0 = client.run(time.process_time)
    figure_logs = {}
    figure_seed = 1 if 1 in seeds else seeds[0]
    pending = {
        # real photodiodes over ``orbits`` of 6000 s (18000 s, the scenario's, by default)
        "real photodiodes": calibration_section(out, seeds, say, stop_time=round(6000.0 * orbits),
                                                pool=pool, priority=PRIORITY["real photodiodes"]),
        "Fig. 17": _fig17(out, orbits, pool, PRIORITY["Fig. 17"]),
        "albedo scenario": _then(_albedo_runs(out, seeds, pool, PRIORITY["albedo scenario"]),
                                 lambda result: _fig18(out, result[1])),
        "attitude scenarios": _then(
            table5(seeds, keep_dir=str(out / "logs"), logs=figure_logs, log_seed=figure_seed,
                   pool=pool, priority=PRIORITY["attitude scenarios"], log_cases=FIGURE_CASES),
            lambda t5: (_attitude_figures(out, figure_logs, figure_seed),
                        _albedo_signal_figure(out, figure_logs, figure_seed)))}
    campaigns = _table6(out, runs, client, stack, force, PRIORITY["Monte Carlo"])
    submitted = sum(len(p.handles) for p in pending.values()) + sum(
        len(c.futures) for c in campaigns.values())
    say(f"{submitted} runs submitted to {len(client.scheduler_info()['workers'])} workers")

    t0 = time.perf_counter()
    maps = sweeps.load_maps(say=say)
    sweeps.altitude_sweep(out, maps)
    _, _, stds = sweeps.longitude_sweep(out, maps)
    timings["Scenario 1"] = time.perf_counter() - t0
    say("Fig. 14, 15: done")

    results = _collect(pending, campaigns, pool, say, started, timings, runs)
    t4, _ = results["albedo scenario"]
    t5 = results["attitude scenarios"]
    t6 = {" ".join(case): _table6_row(c.summarise()) for case, c in campaigns.items()}
    _write_tables(out, t4, cost, t5, t6)
    timings["total"] = time.perf_counter() - started
    busy = _worker_seconds(client.get_task_stream())
    cpu = client.run(time.process_time)
    busy["CPU"] = sum(cpu[w] - cpu0.get(w, 0.0) for w in cpu)
    return _report(out, t4, cost, t5, t6, stds, runs, seeds, timings, maps,
                   results["real photodiodes"], (busy, len(cpu)))


#: the reproduction's task functions, by the section their runs belong to
TASK_SECTIONS = {"miscal_run": "real photodiodes", "ar_miscal_run": "real photodiodes",
                 "fig17_run": "Fig. 17", "table4_run": "albedo scenario",
                 "table5_run": "attitude scenarios", "run": "Monte Carlo"}


def _worker_seconds(records):
    """{section: seconds the workers computed its runs} from Dask's task stream ``records``."""
    from dask.utils import key_split

    out = {}
    for record in records:
        name = TASK_SECTIONS.get(key_split(record["key"]), "other")
        out[name] = out.get(name, 0.0) + sum(s["stop"] - s["start"] for s in record["startstops"]
                                             if s["action"] == "compute")
    return out


def _then(pending, draw):
    """``pending`` whose result, once made, is handed to ``draw`` (the section's figures) too."""
    def finish(results):
        result = pending.result()
        draw(result)
        return result
    return Pending(pending.handles, finish)


#: what a section's end says
DONE = {"Fig. 17": "Fig. 17: done",
        "albedo scenario": "Table 4, Fig. 18: done",
        "attitude scenarios": "Table 5, Fig. 20, 21: done"}


def _collect(pending, campaigns, pool, say, started, timings, runs):
    """Every run's result as it comes back: a campaign's run recorded in its folder at once, a
    section finished (its table made) when its last run is in; a failed table run stops the
    reproduction (what finished stays: the kept logs, the campaigns' records). Returns
    {section: its result}; ``timings`` gets each section's time from ``started`` to its end."""
    section_of = {h: name for name, p in pending.items() for h in p.handles}
    campaign_of = {f: case for case, c in campaigns.items() for f in c.futures}
    left = {name: len(p.handles) for name, p in pending.items()}
    left.update({case: len(c.futures) for case, c in campaigns.items()})
    results = {}
    for name, count in list(left.items()):
        if count == 0 and name in pending:
            results[name] = pending[name].result()
    try:
        for handle in pool.as_completed(list(section_of) + list(campaign_of)):
            if handle in campaign_of:
                case = campaign_of[handle]
                campaigns[case].record(handle)
                left[case] -= 1
                if left[case] == 0:
                    c = campaigns[case]
                    say(f"Table 6: {' '.join(case)}: {len(c.done)} runs")
                    if all(left[k] == 0 for k in campaigns):
                        timings[f"Monte Carlo ({runs} runs x {len(TABLE6_CASES)} cases)"] = (
                            time.perf_counter() - started)
                continue
            name = section_of[handle]
            handle.result()                   # a failed run: its error, now
            left[name] -= 1
            if left[name] == 0:
                results[name] = pending[name].result()
                timings[name] = time.perf_counter() - started
                if DONE.get(name):
                    say(DONE[name])
    except BaseException:
        pool.client.cancel([h for h in list(section_of) + list(campaign_of) if not h.done()])
        raise
    timings.setdefault(f"Monte Carlo ({runs} runs x {len(TABLE6_CASES)} cases)",
                       time.perf_counter() - started)
    return results


def _write_tables(out, t4, cost, t5, t6):
    """Tables 4, 5 and 6 as CSV and JSON, each row beside the paper's number."""
    rows4, data4 = [], {}
    for name in list(PAPER_TABLE4) + ["AR Model (photodiodes)", "raw measurement"]:
        paper = PAPER_TABLE4.get(name, (None, None, None, None))
        r1, r2 = t4["Ref 1"].get(name, {}), t4["Ref 2"].get(name, {})
        c = cost.get(name, {})
        rows4.append([name, r1.get("model_only"), r2.get("model_only"), r1.get("estimation"),
                      r2.get("estimation"), c.get("data_processing_s"), c.get("per_step_s"),
                      *paper])
        data4[name] = {"ours": {"ref1": r1, "ref2": r2, "computation": c},
                       "paper": dict(zip(["model_only_ref1", "model_only_ref2", "estimation_ref1",
                                          "estimation_ref2"], paper))}
    _write_table(out, "table4", ["model", "model_only_ref1", "model_only_ref2", "estimation_ref1",
                                 "estimation_ref2", "data_processing_s", "per_step_s",
                                 "paper_model_only_ref1", "paper_model_only_ref2",
                                 "paper_estimation_ref1", "paper_estimation_ref2"], rows4, data4)
    rows5, data5 = [], {}
    for key, value in t5.items():
        paper = PAPER_TABLE5.get(key[:3])
        rows5.append([*key, value["mean_deg"], value["sun_line_mean_deg"], paper])
        data5[" ".join(key)] = {**value, "paper_deg": paper}
    _write_table(out, "table5", ["sensors", "correction", "method", "css_measurement", "mean_deg",
                                 "sun_line_mean_deg", "paper_deg"], rows5, data5)
    rows6, data6 = [], {}
    for case in TABLE6_CASES:
        row = t6[" ".join(case)]
        paper = PAPER_TABLE6.get((case[0], case[2]), (None, None))
        paper = paper[0] if case[1] == "model4" else paper[1]
        rows6.append([*case, row["nrms_percent"], row["mean_deg"], paper, row["runs"]])
        data6[" ".join(case)] = {**row, "paper_nrms_percent": paper}
    _write_table(out, "table6", ["sensors", "correction", "method", "css_measurement",
                                 "nrms_percent", "mean_deg", "paper_nrms_percent", "runs"],
                 rows6, data6)


def _f(v, digits=4):
    return "-" if v is None else f"{v:.{digits}f}"


def _scenario_parameter(scenario, instance, name):
    params = load(scenario).instances[instance].parameters
    return params.get(name, "the FMU's default")


def _filter_parameter(name):
    return _scenario_parameter("paper-attitude-model4", "filter", name)


def _css_parameter(name):
    return _scenario_parameter("paper-attitude-model4", "css", name)


def _table5_lines(t5):
    lines = ["| sensors | correction | method | CSS measurement | mean error [deg] | about the sun "
             "line [deg] | paper [deg] |", "|---|---|---|---|---|---|---|"]
    for key, value in t5.items():
        paper = PAPER_TABLE5.get(key[:3])
        lines.append(f"| {key[0]} | {key[1]} | {METHOD_NAMES[key[2]]} | {key[3]} | "
                     f"{value['mean_deg']:.3f} | {value['sun_line_mean_deg']:.3f} | "
                     f"{'-' if paper is None else paper} |")
    return lines


def _differences(t5):
    """The report's explanations, with the numbers of this run."""
    def row(*case):
        value = t5.get(case)
        return "-" if value is None else f"{value['mean_deg']:.2f}"

    def line(*case):
        value = t5.get(case)
        return "-" if value is None else f"{value['sun_line_mean_deg']:.2f}"

    over = [f"{' '.join(k)} ({v['mean_deg']:.2f} > {PAPER_TABLE5[k[:3]]})" for k, v in t5.items()
            if k[:3] in PAPER_TABLE5 and v["mean_deg"] > PAPER_TABLE5[k[:3]]]
    return [
        "- Each CSS row against its baselines (TAM+CSS EKF, deg): gyro + magnetometer alone "
        f"{row('tam', 'none', 'ekf', 'photodiodes')}; per photodiode: uncorrected "
        f"{row('tam_css', 'none', 'ekf', 'photodiodes')}, exact albedo removed "
        f"{row('tam_css', 'exact', 'ekf', 'photodiodes')}, Model 4 "
        f"{row('tam_css', 'model4', 'ekf', 'photodiodes')}, AR "
        f"{row('tam_css', 'ar', 'ekf', 'photodiodes')}; the paper's summed vector: uncorrected "
        f"{row('tam_css', 'none', 'ekf', 'vector')}, exact {row('tam_css', 'exact', 'ekf', 'vector')}, "
        f"Model 4 {row('tam_css', 'model4', 'ekf', 'vector')}, AR {row('tam_css', 'ar', 'ekf', 'vector')}.",
        "- The single-frame SVD: per photodiode (a weighted least-squares fit of the currents for "
        f"the sun direction) {row('tam_css', 'model4', 'svd', 'photodiodes')} deg with Model 4, "
        f"{row('tam_css', 'exact', 'svd', 'photodiodes')} with the exact albedo removed; from the "
        f"summed vector {row('tam_css', 'model4', 'svd', 'vector')} and "
        f"{row('tam_css', 'exact', 'svd', 'vector')} (paper 1.87). Summing the currents pours the "
        "albedo and the noise of the photodiodes the sun does not light into the sun vector.",
        "- The filters' errors depend on the gyro (1e-4 rad/s) and magnetometer (300 nT) noise, "
        "which are ours, not the paper's (it does not state them). Rows where ours exceed the "
        "paper's: " + (", ".join(over) or "none") + ".",
        "- CSS alone: the rotation about the sun line is not observable from sun directions; its "
        "part of the error is the 'about the sun line' column. With the albedo in the filter's "
        "model (photodiodes+albedo: the Table 1 lookup onboard) the albedo each photodiode "
        "receives, which depends on the full attitude, makes it observable over the sunlit "
        f"ground: {row('css', 'model4', 'ekf', 'photodiodes+albedo')} deg (about the sun line "
        f"{line('css', 'model4', 'ekf', 'photodiodes+albedo')}), against "
        f"{row('css', 'model4', 'ekf', 'photodiodes')} ({line('css', 'model4', 'ekf', 'photodiodes')}) "
        "with the albedo removed by Model 4; with a constant 0.29 onboard "
        f"{row('css', 'model4', 'ekf', 'photodiodes+albedo:constant')} deg "
        "(fig21c_css_albedo_in_model.png). The multiplicative EKF (MEKF), whose covariance keeps "
        "the rotation about the sun line unobservable where nothing measures it (the EKF on MRPs "
        "gains information about it that no measurement gave): "
        f"{row('css', 'model4', 'mekf', 'photodiodes+albedo')} deg with the albedo in its model, "
        f"{row('css', 'model4', 'mekf', 'photodiodes')} without.",
    ]


def _report(out, t4, cost, t5, t6, stds, runs, seeds, timings, maps, calibration=(), busy=None):
    lines = (_intro_lines(runs, seeds, maps) + _scenario1_lines(stds) + _table4_lines(t4, cost)
             + ["## Attitude estimation (Fig. 20, 21, Table 5)", ""])
    for fig in ("fig20a_tam_css_model4", "fig20b_tam_css_ar", "fig21a_css_model4", "fig21b_css_ar",
                "fig21c_css_albedo_in_model"):
        lines += [f"![{fig}]({fig}.png)", ""]
    lines += _table5_lines(t5) + list(calibration) + _table6_lines(t6, runs)
    lines += ["", "## Where and why our numbers differ", ""] + _differences(t5) + [
              "- Scenario 1 uses the 2018 yearly maps and our photodiode tilt; the paper used its own maps.",
              "", "## Run time", ""]
    lines.append("Scenario 1 and Table 4's computation times in this process; every other section's "
                 "runs on the workers, all submitted at the start: its time is from the start of "
                 "the reproduction to its last result.")
    lines.append("")
    for name, seconds in timings.items():
        lines.append(f"- {name}: {seconds:.0f} s")
    if busy is not None:
        seconds, workers = dict(busy[0]), busy[1]
        cpu = seconds.pop("CPU")
        total = sum(seconds.values())
        lines += ["", f"The workers ran tasks for {total:.0f} s in all ({workers} workers: "
                  f"{total / workers:.0f} s each, {100 * total / workers / timings['total']:.0f} % "
                  "of the total; the tasks' wall time): " + ", ".join(
                      f"{name} {value:.0f} s" for name, value in seconds.items())
                  + f". Their processes' CPU time over the same time: {cpu:.0f} s (less than the "
                  "tasks' time where they waited for a core)."]
    path = out / "report.md"
    with replacing(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path




def _intro_lines(runs, seeds, maps):
    return ["# albedo-cosim: the paper reproduced", "",
             "Cilden-Guler, Schaub, Hajiyev, Kaymaz, *Attitude Estimation with Albedo Interference on "
             "Sun Sensor Measurements*: every table beside the paper's numbers, and the figures. "
             f"Seeds {list(seeds)} for Tables 4 and 5; {runs} Monte Carlo runs per case for Table 6.", "",
             "## Assumptions (what the paper leaves open)", "",
             "- CSS: 24 photodiodes, CSS platforms on all six faces with four photodiodes each, tilted "
             "30 deg from the face normal (our reading of Fig. 10), 60 deg half field of view, 1 A in "
             "full sun; white noise 2 % of 1 A on every photodiode and sample; 1 Hz.",
             "- Magnetometer 300 nT (1 sigma per axis); gyro 1e-4 rad/s per sample and a constant bias "
             "drawn from N(0, (1e-3 rad/s)^2) per axis; star tracker 1 arcsec.",
             "- Truth: I = diag(0.055, 0.055, 0.017) kg m^2, random initial attitude from the seed, "
             "initial rate [0.05, -0.03, 0.02] rad/s, torque-free; orbit 730 km, 96.5 deg, e = 0.001, "
             "RAAN 60 deg (our choice), SGP4.",
             "- Reference albedo (both references): CERES 2018 yearly clear sky 1x1 (the paper's "
             "monthly March 2018 and July 2008-2018 maps are not among the public files we have); "
             "Ref 1 starts 2018-03-01, Ref 2 2018-07-01. Model 1 = CERES 2018 all sky, Model 2 = clear "
             "sky at 10x10, Model 3 = Table 1 lookup (season 2 for Ref 1, 3 for Ref 2), Model 4 = 0.29, "
             "Model 5 = 0.15.",
             f"- Maps used here: clear sky {maps['clear'].name}, all sky {maps['all'].name}.",
             "- Filters: start 5 deg off the truth about a seeded axis, bias 0. Per photodiode (our "
             "default): each lit photodiode's current less the albedo removed from it, R = the "
             "photodiode noise plus the removed albedo's uncertainty; the paper's summed vector "
             f"(Eq. 25): R adds {_filter_parameter('css_model_std')} A per component for the albedo "
             "the correction leaves.",
             f"- Photodiodes clipped at 0 after the noise: {_css_parameter('clip_at_zero')}.", "",
             "## Metrics", "",
             "- Albedo RMS error: over the first 1000 s, the RMS of the norm of the error of the albedo "
             "vector in B [A] (the paper does not state its metric or units).",
             "- Mean attitude error: the mean over the first 1000 s of the principal angle between "
             "the estimated and the true attitude [deg].",
             "- NRMS (Table 6): 100 sqrt(sum_k |sigma_est,k - sigma_k|^2 / sum_k |sigma_k|^2) [%] over "
             "the first 1000 s, the estimate taken in the MRP set closest to the truth; averaged over "
             "the runs.", ""]


def _scenario1_lines(stds):
    lines = ["## Scenario 1 (Fig. 14, 15)", "",
             "![Fig. 14](fig14_altitude.png)", "", "![Fig. 15](fig15_longitude.png)", "",
             "Standard deviation over longitude of the face-4 CSS-1 albedo current [A]:", "",
             "| latitude | clear: ours | clear: paper | all: ours | all: paper |", "|---|---|---|---|---|"]
    for j, lat in enumerate(sweeps.LATITUDES):
        lines.append(f"| {lat:+.0f} | {stds['clear'][j]:.4f} | {sweeps.PAPER_STD['clear'][j]:.3f} | "
                     f"{stds['all'][j]:.4f} | {sweeps.PAPER_STD['all'][j]:.3f} |")
    return lines


def _table4_lines(t4, cost):
    lines = ["", "## Albedo estimation (Fig. 17, 18, Table 4)", "",
              "![Fig. 17](fig17_reference_albedo.png)", "",
              "![Fig. 18, Ref 1](fig18_models_ref1.png)", "", "![Fig. 18, Ref 2](fig18_models_ref2.png)", "",
              "| model | model only Ref 1 / Ref 2 (paper) | estimation Ref 1 / Ref 2 (paper) | "
              "data processing [s] | model + estimation per step [ms] |", "|---|---|---|---|---|"]
    for name, paper in PAPER_TABLE4.items():
        r1, r2, c = t4["Ref 1"].get(name, {}), t4["Ref 2"].get(name, {}), cost.get(name, {})
        lines.append(f"| {name} | {_f(r1.get('model_only'))} / {_f(r2.get('model_only'))} "
                     f"({_f(paper[0])} / {_f(paper[1])}) | {_f(r1.get('estimation'))} / "
                     f"{_f(r2.get('estimation'))} ({_f(paper[2])} / {_f(paper[3])}) | "
                     f"{_f(c.get('data_processing_s'), 3)} | "
                     f"{_f(None if c.get('per_step_s') is None else c['per_step_s'] * 1e3, 3)} |")
    raw1, raw2 = t4["Ref 1"]["raw measurement"]["estimation"], t4["Ref 2"]["raw measurement"]["estimation"]
    pd1 = t4["Ref 1"]["AR Model (photodiodes)"]["estimation"]
    pd2 = t4["Ref 2"]["AR Model (photodiodes)"]["estimation"]
    lines += [f"| AR Model per photodiode | | {_f(pd1)} / {_f(pd2)} | | |",
              f"| raw measurement z | | {_f(raw1)} / {_f(raw2)} | | |", "",
              "The paper's computation times are for its own code and machine; ours are measured here "
              "(the data processing is reading the map and precomputing the integral).", ""]
    return lines


def _table6_lines(t6, runs):
    lines = ["", f"## Monte Carlo (Table 6, {runs} runs per case)", "",
             "| sensors | correction | method | CSS measurement | NRMS [%] | mean error [deg] "
             "| paper NRMS [%] |", "|---|---|---|---|---|---|---|"]
    for key, row in t6.items():
        case = key.split()
        paper = PAPER_TABLE6.get((case[0], case[2]), (None, None))[0 if case[1] == "model4" else 1]
        lines.append(f"| {case[0]} | {case[1]} | {METHOD_NAMES[case[2]]} | {case[3]} | "
                     f"{_f(row['nrms_percent'], 2)} | {_f(row['mean_deg'], 3)} | {_f(paper, 2)} |")
    return lines


__all__ = ["reproduce"]
