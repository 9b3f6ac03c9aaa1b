"""The paper's Table 4 (albedo estimation) and Table 5 (attitude estimation), run through the
co-simulation master and evaluated from the MCAP logs, over several seeds."""

import hashlib
import os
import tempfile

import numpy as np

from . import evaluate
from .pool import InProcess, Pending
from ..runtime.master import run
from ..runtime.mcapread import read_log
from ..runtime.scene import SCENE_SCHEMA_NAME
from ..runtime.scenario import apply_overrides, load, parse_connection

#: where the attitude scenarios' CSS albedo correction comes from: the scenario it starts from and
#: the sources of the filter's albedo inputs (per photodiode, and the vector) that replace model4's
CORRECTIONS = {
    "none": ("paper-attitude-model4", None),                      # nothing removed
    "exact": ("paper-attitude-model4", "css"),                    # the true albedo removed
    "model4": ("paper-attitude-model4", "model4"),                # Model 4 (constant 0.29)
    "ar": ("paper-attitude-ar", "ar"),                            # the AR estimator
}


def attitude_scenario(correction, seed=None, stop_time=None, step_size=None):
    """The paper's attitude scenario with the CSS albedo ``correction`` (a key of CORRECTIONS):
    'model4' and 'ar' are the built-in scenarios; 'none' and 'exact' are paper-attitude-model4
    with the filter's albedo inputs left unconnected or fed from the CSS's true albedo."""
    if correction not in CORRECTIONS:
        raise ValueError(f"correction={correction!r}: choose one of {', '.join(CORRECTIONS)}")
    name, source = CORRECTIONS[correction]
    sc = load(name, seed=seed, stop_time=stop_time, step_size=step_size)
    if correction in ("model4", "ar"):
        return sc
    kept = [c for c in sc.connections if "model4" not in (c.source, c.target)]
    if source is not None:
        kept += [parse_connection(f"{source}.I_albedo -> filter.I_albedo", sc.path),
                 parse_connection(f"{source}.albedo_B -> filter.albedo_B", sc.path)]
    sc.connections = kept
    del sc.instances["model4"]
    sc.shared = {k: {"value": v["value"], "to": [t for t in v["to"] if t[0] != "model4"]}
                 for k, v in sc.shared.items()}
    sc.name = f"paper-attitude-{correction}"
    sc.text += (f"\n# run as {sc.name}: paper-attitude-model4 without model4; the filter's albedo "
                f"inputs {'from css.I_albedo and css.albedo_B' if source else 'unconnected'}\n")
    return sc


def _log_name(name, seed, overrides):
    """A file name for a run, stable across processes (a digest of the overrides)."""
    digest = hashlib.sha256("\n".join(overrides).encode()).hexdigest()[:10]
    return f"{name}_seed{seed}_{digest}.mcap"


def _run(name, seed, overrides=(), stop_time=None, keep_dir=None, epoch=None, scenario=None):
    """The log of one run of ``scenario`` (or of the scenario ``name``) with ``overrides``; with
    ``keep_dir``, kept there as ``name``_seed<seed>_<digest>.mcap (the name given, so that the
    rows of one scenario run with different parameter sets keep a log each: :func:`_kept_path`)."""
    sc = scenario if scenario is not None else load(name, seed=seed, stop_time=stop_time)
    sc = apply_overrides(sc, list(overrides))
    if epoch is not None:
        sc.epoch_utc = epoch
    if keep_dir is None:
        sc.scene = False            # a log read for its numbers only: no review scene
    folder = keep_dir or tempfile.mkdtemp(prefix="albedo_cosim_paper_")
    path = os.path.join(folder, _log_name(name, seed, list(overrides)))
    if os.path.exists(path):
        os.unlink(path)
    run(sc, path, say=lambda line: None)
    log = read_log(path)
    if keep_dir is None:
        os.unlink(path)
        os.rmdir(folder)
    return log


def _kept_path(keep_dir, name, seed, overrides=()):
    """Where :func:`_run` keeps the log of that run in ``keep_dir`` (None without one)."""
    return None if keep_dir is None else os.path.join(keep_dir, _log_name(name, seed, list(overrides)))


def _log_back(log, path, want):
    """What a task hands back of its log: nothing unless ``want``; the path where it is kept
    (the caller reads it, a log is not sent between processes), else the log itself."""
    if not want:
        return None
    return path if path is not None else log


def _analysed(topic, schema):
    """The topics an analysis reads back from a kept log: all but the review scene
    (foxglove.SceneUpdate), which no table or figure reads and which is most of a log's messages
    (reproduce's main process held 5.9 GB with the 37 Table 5 logs of one seed decoded whole)."""
    return schema != SCENE_SCHEMA_NAME


def as_log(kept):
    """The log a task handed back (:func:`_log_back`): read from its path without the review
    scene (:func:`_analysed`; the file keeps it), or as it came."""
    return read_log(kept, _analysed) if isinstance(kept, str) else kept


TABLE4_SPECS = ([f"model{i}.albedo_B" for i in range(1, 6)]
                + [f"kf{i}.albedo_est_B" for i in range(1, 6)]
                + ["ar.albedo_est_B", "ar.albedo_meas_B", "ar_pd.albedo_est_B"])


def table4_run(seed, overrides, keep_dir, epoch, until, want_log):
    """One run of Table 4 (a task): {"err": {spec: (rms_norm, rms_component)}, "log"}."""
    log = _run("paper-albedo", seed, overrides, keep_dir=keep_dir, epoch=epoch)
    path = _kept_path(keep_dir, "paper-albedo", seed, overrides)
    err = evaluate.albedo_errors(log, "css", TABLE4_SPECS, until)
    return {"err": {spec: _pair(err[spec]) for spec in TABLE4_SPECS},
            "log": _log_back(log, path, want_log)}


def table4(seeds=(1, 2, 3), until=1000.0, keep_dir=None, epoch=None, season=None, logs=None,
           pool=None, priority=0):
    """Albedo RMS errors of paper-albedo, averaged over ``seeds``: Ref 1 (the scenario's
    2018-03-01) by default, or from ``epoch`` with Model 3 in ``season``; each seed's log is
    appended to ``logs`` if given.

    Returns {row: {"model_only": (norm, component) or None, "estimation": (norm, component)}} with
    rows "Model 1" .. "Model 5", "AR Model" (the paper's, on the summed vector), "AR Model
    (photodiodes)" (on each photodiode's current) and "raw measurement". ``pool``: where the runs
    go (:mod:`cosim.analysis.pool`; this process by default); with ``pool``, the table is
    returned as a :class:`pool.Pending` (its ``result()``) for the caller to collect.
    """
    overrides = [] if season is None else [f"model3.lookup_season={season}"]
    where = pool or InProcess()
    handles = [where.submit(table4_run, seed, overrides, keep_dir, epoch, until, logs is not None,
                            priority=priority) for seed in seeds]
    pending = Pending(handles, lambda results: _table4_rows(results, logs))
    return pending if pool is not None else pending.result()


def _table4_rows(results, logs):
    rows = {}
    for result in results:
        if logs is not None:
            logs.append(as_log(result["log"]))
        err = result["err"]
        for i in range(1, 6):
            row = rows.setdefault(f"Model {i}", {"model_only": [], "estimation": []})
            row["model_only"].append(err[f"model{i}.albedo_B"])
            row["estimation"].append(err[f"kf{i}.albedo_est_B"])
        rows.setdefault("AR Model", {"model_only": None, "estimation": []})["estimation"].append(
            err["ar.albedo_est_B"])
        rows.setdefault("raw measurement", {"model_only": None, "estimation": []})["estimation"].append(
            err["ar.albedo_meas_B"])
        rows.setdefault("AR Model (photodiodes)", {"model_only": None, "estimation": []})[
            "estimation"].append(err["ar_pd.albedo_est_B"])
    return {name: {k: (None if v is None else tuple(np.mean(v, axis=0).tolist())) for k, v in row.items()}
            for name, row in rows.items()}


def _pair(e):
    return (e["rms_norm"], e["rms_component"])


#: Table 5's rows with their baselines: (sensors, correction, method, css_measurement)
TABLE5_CASES = (
    [("tam", "none", "ekf", "photodiodes")]
    + [(sensors, correction, method, path)
       for path in ("photodiodes", "vector")
       for sensors, method in (("tam_css", "ekf"), ("tam_css", "svd_ekf"), ("tam_css", "svd"),
                               ("css", "ekf"))
       for correction in ("none", "exact", "model4", "ar")]
    # the CSS-only EKF with the albedo in its measurement model: the onboard Table 1 lookup (the
    # default), and the constant 0.29 that shows what a poor onboard model costs; the
    # multiplicative EKF without and with it
    + [("css", "model4", "ekf", "photodiodes+albedo"),
       ("css", "model4", "ekf", "photodiodes+albedo:constant"),
       ("css", "model4", "mekf", "photodiodes"),
       ("css", "model4", "mekf", "photodiodes+albedo")])

#: the css_measurement of a Table 5 case with the albedo in the filter's model -> onboard model
ALBEDO_IN_MODEL = {"photodiodes+albedo": "lookup", "photodiodes+albedo:constant": "constant"}


def table5_case_overrides(case):
    """The --set texts of a Table 5 case."""
    sensors, correction, method, path = case
    onboard = ALBEDO_IN_MODEL.get(path)
    if onboard is not None:
        path = "photodiodes"
    out = [f'filter.method="{method}"', f'filter.sensors="{sensors}"',
           f'filter.css_measurement="{path}"']
    if onboard is not None:
        out += ["filter.albedo_in_model=true", f'filter.onboard_albedo="{onboard}"']
    if correction == "ar":
        out.append(f'ar.measurement="{path}"')
    return out


def table5_run(case, seed, until, keep_dir, want_log):
    """One run of Table 5 (a task): the seed's mean errors and covariance bounds, and its log."""
    sc = attitude_scenario(case[1], seed=seed)
    overrides = table5_case_overrides(case)
    log = _run(sc.name, seed, overrides, keep_dir=keep_dir, scenario=sc)
    path = _kept_path(keep_dir, sc.name, seed, overrides)
    e = evaluate.attitude_errors(log, until=until)
    b = evaluate.covariance_bounds(log, after=100.0, until=until)
    return {"errors": {k: e[k] for k in ("mean_deg", "sun_line_mean_deg", "other_mean_deg")},
            "bounds": {k: b[k] for k in ("inside_3sigma", "ratio")},
            "log": _log_back(log, path, want_log)}


def table5(seeds=(1, 2, 3), until=1000.0, keep_dir=None, cases=None, logs=None, log_seed=1,
           pool=None, priority=0, log_cases=None):
    """Mean attitude errors [deg] of the paper's attitude scenarios, averaged over ``seeds``.

    ``cases``: (sensors, correction, method, css_measurement) tuples (default TABLE5_CASES).
    Returns {case: {"mean_deg", "sun_line_mean_deg", "other_mean_deg", "per_seed": [...],
    "inside_3sigma": [...], "sigma_ratio": [...]}} with, per seed, the fraction of the steps
    after 100 s whose error is inside the filter's published 3 sigma and the mean 3 sigma over
    the mean error (:func:`evaluate.covariance_bounds`). With a dict ``logs``, each case's log of
    seed ``log_seed`` is kept there under its case (only the cases in ``log_cases``, when given:
    a log read back is large, and a figure needs few of them). ``pool``, ``priority``: as
    :func:`table4`.
    """
    where = pool or InProcess()
    runs = [(case, seed) for case in cases or TABLE5_CASES for seed in seeds]
    handles = [where.submit(table5_run, case, seed, until, keep_dir,
                            logs is not None and seed == log_seed
                            and (log_cases is None or case in log_cases), priority=priority)
               for case, seed in runs]
    pending = Pending(handles, lambda results: _table5_rows(runs, results, logs))
    return pending if pool is not None else pending.result()


def _table5_rows(runs, results, logs):
    grouped = {}
    for (case, seed), result in zip(runs, results):
        grouped.setdefault(case, []).append(result)
        if result["log"] is not None:
            logs[case] = as_log(result["log"])
    out = {}
    for case, group in grouped.items():
        per = [r["errors"] for r in group]
        bounds = [r["bounds"] for r in group]
        out[case] = {
            "mean_deg": float(np.mean([p["mean_deg"] for p in per])),
            "sun_line_mean_deg": float(np.mean([p["sun_line_mean_deg"] for p in per])),
            "other_mean_deg": float(np.mean([p["other_mean_deg"] for p in per])),
            "per_seed": [p["mean_deg"] for p in per],
            "inside_3sigma": [b["inside_3sigma"] for b in bounds],
            "sigma_ratio": [b["ratio"] for b in bounds]}
    return out


def window_mean(log, window):
    """[deg] the filter's mean attitude error over window[0] < t <= window[1] [s]."""
    series = evaluate.attitude_errors(log, until=window[1])["series_deg"]
    t = log.instance("truth")["time"][:series.size]
    return float(series[t > window[0] + 1e-9].mean())


#: paper-attitude-miscal's calibration errors (the truth's) and the filter's prior of them
MISCAL = {"css.scale_error_std": 0.03, "css.misalignment_std_deg": 1.0, "css.bias_std_A": 0.005}


def miscal_scenario(variant, seed=None, stop_time=None, calibrate="full"):
    """The calibration scenarios: ``variant`` "perfect" (paper-attitude-model4 over the same
    time, perfect photodiodes), "miscal" (paper-attitude-miscal with ``calibrate``), "ar-perfect"
    (paper-attitude-ar) and "ar-miscal" (paper-attitude-ar with the miscalibrated photodiodes of
    paper-attitude-miscal, the filter calibrating them with ``calibrate`` and the AR estimator
    fed that calibration around the loop; the filter removes the AR's prediction, made before
    the reading it uses too: docs/photodiodes.md)."""
    base = {"perfect": "paper-attitude-model4", "miscal": "paper-attitude-miscal",
            "ar-perfect": "paper-attitude-ar", "ar-miscal": "paper-attitude-ar"}[variant]
    stop = stop_time if stop_time is not None else load("paper-attitude-miscal").stop_time
    sc = load(base, seed=seed, stop_time=stop)
    sets = []
    if variant == "miscal":
        sets.append(f'filter.calibrate="{calibrate}"')
    if variant == "ar-miscal":
        sets += [f"{k}={v}" for k, v in MISCAL.items()] + [f'filter.calibrate="{calibrate}"']
        if calibrate != "none":
            sets.append("ar.use_calibration=true")
            for out, inp in (("css_scale_est", "css_scale"), ("css_bias_est", "css_bias"),
                             ("css_normals_est_B", "css_normals_B"),
                             ("css_normal_std", "css_normal_std"),
                             ("css_scale_std", "css_scale_std"), ("css_bias_std", "css_bias_std")):
                sc.connections.append(parse_connection(f"filter.{out} -> ar.{inp}", sc.path))
            # the filter reads the same photodiodes the AR has just corrected its estimate with:
            # it removes the AR's prediction, made before that reading (independent of its noise)
            sc.connections = [c for c in sc.connections
                              if not (c.source == "ar" and c.target == "filter"
                                      and c.source_var == "I_albedo_est")]
            sc.connections.append(parse_connection("ar.I_albedo_pred -> filter.I_albedo", sc.path))
        sc.name = "paper-attitude-ar-miscal"
    return apply_overrides(sc, sets)


def miscal_run(variant, seed, stop_time, mode, window, keep_dir, want_log, want_errors):
    """One run of :func:`miscal_table` (a task): {"mean_deg", "cal" (scale, bias, normal RMS at
    the end, or None on perfect photodiodes), "errors" (evaluate.calibration_errors, if
    ``want_errors``), "log"}."""
    sc = miscal_scenario(variant, seed=seed, stop_time=stop_time, calibrate=mode)
    log = _run(f"{sc.name}-{mode}", seed, [], keep_dir=keep_dir, scenario=sc)
    path = _kept_path(keep_dir, f"{sc.name}-{mode}", seed)
    out = {"mean_deg": window_mean(log, window), "cal": None, "errors": None,
           "log": _log_back(log, path, want_log)}
    if variant == "miscal":
        c = evaluate.calibration_errors(log)
        out["cal"] = (c["scale_rms"][-1], c["bias_rms"][-1], c["normal_rms_deg"][-1])
        if want_errors:
            out["errors"] = c
    return out


def miscal_table(seeds=(1, 2, 3), window=(12000.0, 18000.0), modes=("none", "bias", "full"),
                 stop_time=None, keep_dir=None, logs=None, errors=None, pool=None, priority=0):
    """The TAM + CSS EKF on real photodiodes: {row: {"mean_deg", "per_seed", and for the
    miscalibrated rows the calibration's RMS errors at the end ("scale_rms", "bias_rms" [A],
    "normal_rms_deg", per seed lists beside)}} with rows "perfect" (paper-attitude-model4, the
    same seeds and window) and "calibrate <mode>" (paper-attitude-miscal); the mean attitude
    error over ``window`` [s]. With a dict ``logs``, each row's logs are kept there; with a dict
    ``errors``, each miscalibrated row's calibration errors (evaluate.calibration_errors) of its
    first seed. ``pool``, ``priority``: as :func:`table4`."""
    where = pool or InProcess()
    runs = [(row, variant, mode, seed) for row, variant, mode in [("perfect", "perfect", "none")]
            + [(f"calibrate {m}", "miscal", m) for m in modes] for seed in seeds]
    handles = [where.submit(miscal_run, variant, seed, stop_time, mode, window, keep_dir,
                            logs is not None, errors is not None and seed == seeds[0],
                            priority=priority)
               for row, variant, mode, seed in runs]
    pending = Pending(handles, lambda results: _miscal_rows(runs, results, logs, errors))
    return pending if pool is not None else pending.result()


def _miscal_rows(runs, results, logs, errors):
    grouped = {}
    for (row, *_), result in zip(runs, results):
        grouped.setdefault(row, []).append(result)
        if logs is not None:
            logs.setdefault(row, []).append(as_log(result["log"]))
        if result["errors"] is not None:
            errors[row] = result["errors"]
    out = {}
    for row, group in grouped.items():
        per = [r["mean_deg"] for r in group]
        cal = [r["cal"] for r in group if r["cal"] is not None]
        out[row] = {"mean_deg": float(np.mean(per)), "per_seed": per}
        if cal:
            for i, key in enumerate(("scale_rms", "bias_rms", "normal_rms_deg")):
                out[row][key] = float(np.mean([c[i] for c in cal]))
                out[row][key + "_per_seed"] = [float(c[i]) for c in cal]
    return out


AR_MISCAL_ROWS = (("perfect", "ar-perfect", "none"), ("calibrated", "ar-miscal", "full"),
                  ("uncalibrated", "ar-miscal", "none"))


def ar_miscal_run(variant, seed, stop_time, mode, window, keep_dir, want_log, runner=None):
    """One run of :func:`ar_miscal_table` (a task): {"rms_A", "filter_deg", "log"}."""
    sc = miscal_scenario(variant, seed=seed, stop_time=stop_time, calibrate=mode)
    name = f"{sc.name}-{mode}"
    if runner is not None:
        log, path = runner(sc, name, seed), None
    else:
        log, path = _run(name, seed, [], keep_dir=keep_dir, scenario=sc), _kept_path(keep_dir, name, seed)
    err = evaluate.albedo_errors(log, "css", ["ar.albedo_est_B"], until=window[1],
                                 after=window[0])["ar.albedo_est_B"]
    return {"rms_A": err["rms_norm"], "filter_deg": window_mean(log, window),
            "log": _log_back(log, path, want_log)}


def ar_miscal_table(seeds=(1, 2, 3), window=(12000.0, 18000.0), stop_time=None, keep_dir=None,
                    logs=None, rows=None, runner=None, pool=None, priority=0):
    """The AR albedo estimate on real photodiodes: {row: {"rms_A", "per_seed", "filter_deg"}}
    for "perfect" (paper-attitude-ar), "calibrated" (the miscalibrated photodiodes, the filter
    calibrating them and the AR fed that calibration) and "uncalibrated" (the same photodiodes,
    calibrate none): the RMS norm of the albedo vector's error over ``window`` [s], and the
    filter's mean attitude error beside it. ``rows``: only these (default: all three);
    ``runner(scenario, name, seed)``: the log of one run (default: :func:`_run` into
    ``keep_dir``; a runner runs in this process: not with ``pool``). ``pool``, ``priority``: as
    :func:`table4`."""
    if runner is not None and pool is not None:
        raise ValueError("ar_miscal_table: a runner runs in this process; give runner or pool")
    where = pool or InProcess()
    runs = [(row, variant, mode, seed) for row, variant, mode in AR_MISCAL_ROWS
            if rows is None or row in rows for seed in seeds]
    handles = [where.submit(ar_miscal_run, variant, seed, stop_time, mode, window, keep_dir,
                            logs is not None, runner, priority=priority)
               for row, variant, mode, seed in runs]
    pending = Pending(handles, lambda results: _ar_miscal_rows(runs, results, logs))
    return pending if pool is not None else pending.result()


def _ar_miscal_rows(runs, results, logs):
    grouped = {}
    for (row, *_), result in zip(runs, results):
        grouped.setdefault(row, []).append(result)
        if logs is not None:
            logs.setdefault(row, []).append(as_log(result["log"]))
    return {row: {"rms_A": float(np.mean([r["rms_A"] for r in group])),
                  "per_seed": [r["rms_A"] for r in group],
                  "filter_deg": float(np.mean([r["filter_deg"] for r in group]))}
            for row, group in grouped.items()}
