"""The paper's Table 4 (albedo estimation) and Table 5 (attitude estimation), run through the
co-simulation master and evaluated from the MCAP logs, over several seeds."""

import os
import tempfile

import numpy as np

from . import evaluate
from .master import run
from .mcapread import read_log
from .scenario import apply_overrides, load

#: the paper's numbers (Cilden-Guler et al., Table 4 and Table 5)
PAPER_TABLE4 = {  # name: (model only Ref 1, Ref 2, estimation Ref 1, Ref 2)
    "Model 1": (0.1201, 0.0902, 0.0028, 0.0027), "Model 2": (0.0395, 0.0216, 0.0028, 0.0027),
    "Model 3": (0.0991, 0.0612, 0.0028, 0.0027), "Model 4": (0.0277, 0.0647, 0.0028, 0.0027),
    "Model 5": (0.0897, 0.1274, 0.0028, 0.0027), "AR Model": (None, None, 0.0094, 0.0111),
}
PAPER_TABLE5 = {  # (sensors, correction, method): mean attitude error [deg]
    ("tam_css", "model4", "svd"): 1.87, ("tam_css", "model4", "svd_ekf"): 0.58,
    ("tam_css", "model4", "ekf"): 0.54, ("tam_css", "ar", "svd"): 2.35,
    ("tam_css", "ar", "svd_ekf"): 1.45, ("tam_css", "ar", "ekf"): 1.09,
    ("css", "model4", "ekf"): 2.45, ("css", "ar", "ekf"): 1.92,
}


def _run(name, seed, overrides=(), stop_time=None, keep_dir=None, epoch=None):
    sc = apply_overrides(load(name, seed=seed, stop_time=stop_time), list(overrides))
    if epoch is not None:
        sc.epoch_utc = epoch
    folder = keep_dir or tempfile.mkdtemp(prefix="albedo_cosim_paper_")
    path = os.path.join(folder, f"{name}_seed{seed}_{abs(hash(tuple(overrides))) % 10**8}.mcap")
    if os.path.exists(path):
        os.unlink(path)
    run(sc, path, say=lambda line: None)
    log = read_log(path)
    if keep_dir is None:
        os.unlink(path)
        os.rmdir(folder)
    return log


def table4(seeds=(1, 2, 3), until=1000.0, keep_dir=None, epoch=None, season=None, logs=None):
    """Albedo RMS errors of paper-albedo, averaged over ``seeds``: Ref 1 (the scenario's
    2018-03-01) by default, or from ``epoch`` with Model 3 in ``season``; each seed's log is
    appended to ``logs`` if given.

    Returns {row: {"model_only": (norm, component) or None, "estimation": (norm, component)}} with
    rows "Model 1" .. "Model 5", "AR Model" and "raw measurement".
    """
    rows = {}
    overrides = [] if season is None else [f"model3.lookup_season={season}"]
    for seed in seeds:
        log = _run("paper-albedo", seed, overrides, keep_dir=keep_dir, epoch=epoch)
        if logs is not None:
            logs.append(log)
        specs = [f"model{i}.albedo_B" for i in range(1, 6)] + \
                [f"kf{i}.albedo_est_B" for i in range(1, 6)] + ["ar.albedo_est_B", "ar.albedo_meas_B"]
        err = evaluate.albedo_errors(log, "css", specs, until)
        for i in range(1, 6):
            row = rows.setdefault(f"Model {i}", {"model_only": [], "estimation": []})
            row["model_only"].append(_pair(err[f"model{i}.albedo_B"]))
            row["estimation"].append(_pair(err[f"kf{i}.albedo_est_B"]))
        rows.setdefault("AR Model", {"model_only": None, "estimation": []})["estimation"].append(
            _pair(err["ar.albedo_est_B"]))
        rows.setdefault("raw measurement", {"model_only": None, "estimation": []})["estimation"].append(
            _pair(err["ar.albedo_meas_B"]))
    return {name: {k: (None if v is None else tuple(np.mean(v, axis=0).tolist())) for k, v in row.items()}
            for name, row in rows.items()}


def _pair(e):
    return (e["rms_norm"], e["rms_component"])


def table5(seeds=(1, 2, 3), until=1000.0, keep_dir=None, cases=None, logs=None, log_seed=1):
    """Mean attitude errors [deg] of the paper's attitude scenarios, averaged over ``seeds``.

    Returns {(sensors, correction, method): {"mean_deg", "sun_line_mean_deg", "other_mean_deg",
    "per_seed": [...]}}. With a dict ``logs``, each case's log of seed ``log_seed`` is kept there
    under its (sensors, correction, method) key.
    """
    cases = cases or list(PAPER_TABLE5)
    out = {}
    for sensors, correction, method in cases:
        scenario = "paper-attitude-ar" if correction == "ar" else "paper-attitude-model4"
        per = []
        for seed in seeds:
            log = _run(scenario, seed, [f"filter.method={method!r}".replace("'", '"'),
                                        f'filter.sensors="{sensors}"'], keep_dir=keep_dir)
            per.append(evaluate.attitude_errors(log, until=until))
            if logs is not None and seed == log_seed:
                logs[(sensors, correction, method)] = log
        out[(sensors, correction, method)] = {
            "mean_deg": float(np.mean([p["mean_deg"] for p in per])),
            "sun_line_mean_deg": float(np.mean([p["sun_line_mean_deg"] for p in per])),
            "other_mean_deg": float(np.mean([p["other_mean_deg"] for p in per])),
            "per_seed": [p["mean_deg"] for p in per]}
    return out
