"""The paper-level numbers of issues 22 and 23 ("What it must show"), each beside its baseline:
long runs that do not belong in the test suite (run them under the shared lock).

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/estimator_targets.py table5 --seeds 1,2,3
    ... dropout --seeds 1,2,3          # a 2-s gyro dropout (fault nan at 30-32 s) against none
    ... step --seeds 1,2,3             # --step-size 0.5 against 1.0 (model4, ar)
    ... miscal --seeds 1,2,3           # paper-attitude-miscal, calibrate none / bias / full
    ... ar-miscal --seeds 1,2,3        # the AR albedo estimate on the same photodiodes
    ... nees --seeds 1,...,12          # the full state's NEES of calibrate = full, over the
                                       # last third of the run (the issue's window) and t > 100 s
    ... nees --seeds 1,...,12 --keep-dir DIR --replay-set bias_rw_std=0   # a filter parameter
                                       # changed, replayed open loop on the kept logs

Each prints one line per row (means over the seeds, per seed in brackets). ``--stop-time``
shortens the miscalibrated runs (default: the scenario's 18000 s; the window is the last third).
Without the CERES 1 x 1 clear-sky map at hand (``$ALBEDO_COSIM_DATA`` or the user's cache) it
exits with status 2 before running anything. ``--keep-dir DIR`` keeps the miscalibrated runs' logs (for benchmarks/calibration_diagnostics.py);
ar-miscal and nees read a complete log of the same length kept there instead of running it
again. nees prints the NEES of each block of the state beside the full state's (attitude, gyro
bias, the photodiodes' bias, scale and tilts, each against its own 95 % bounds).
"""

import argparse
import os
import time

import numpy as np
from scipy.stats import chi2

from cosim.analysis import evaluate
from cosim.analysis.reproduce import maps_or_exit
from cosim.runtime.mcapread import read_log
from cosim.analysis.tables import (_log_name, _run, attitude_scenario, ar_miscal_table, miscal_scenario,
                                   miscal_table, table5, table5_case_overrides)

#: the Table 5 rows the issues name, with their baselines
TABLE5 = [("tam", "none", "ekf", "photodiodes"),
          ("tam_css", "none", "ekf", "photodiodes"),
          ("tam_css", "exact", "ekf", "photodiodes"),
          ("tam_css", "model4", "ekf", "photodiodes"),
          ("tam_css", "ar", "ekf", "photodiodes"),
          ("tam_css", "model4", "svd", "photodiodes"),
          ("tam_css", "ar", "svd", "photodiodes"),
          ("css", "model4", "ekf", "photodiodes"),
          ("css", "ar", "ekf", "photodiodes"),
          ("css", "model4", "mekf", "photodiodes"),
          ("css", "model4", "ekf", "photodiodes+albedo"),
          ("css", "model4", "mekf", "photodiodes+albedo")]


def _fmt(values, digits=3):
    return ", ".join(f"{v:.{digits}f}" for v in values)


def cmd_table5(seeds, args):
    rows = table5(seeds, cases=TABLE5)
    print(f"Table 5, seeds {list(seeds)}, mean error over the first 1000 s [deg]; after 100 s: "
          "fraction inside the published 3 sigma, mean 3 sigma / mean error")
    for case, row in rows.items():
        print(f"{'-'.join(case):42s} {row['mean_deg']:.3f} ({_fmt(row['per_seed'])})  sun line "
              f"{row['sun_line_mean_deg']:.3f}  inside 3s ({_fmt(row['inside_3sigma'], 3)})  "
              f"3s/err ({_fmt(row['sigma_ratio'], 2)})")


def _series(correction, seed, stop_time, step=None, faults=None, extra=()):
    sc = attitude_scenario(correction, seed=seed, stop_time=stop_time, step_size=step)
    if faults:
        sc.faults = faults
    case = ("tam_css", correction, "ekf", "photodiodes")
    log = _run(sc.name, seed, table5_case_overrides(case) + list(extra), scenario=sc)
    series = evaluate.attitude_errors(log, until=stop_time)["series_deg"]
    return log.instance("truth")["time"][:series.size], series


def cmd_dropout(seeds, args):
    fault = [{"signal": "truth.omega_meas_B", "start": 30.0, "stop": 32.0, "kind": "nan"}]
    ratios = []
    for seed in seeds:
        t, plain = _series("model4", seed, 120.0)
        _, cut = _series("model4", seed, 120.0, faults=fault)
        window = (t > 33.0 - 1e-9) & (t <= 120.0 + 1e-9)
        ratios.append(cut[window].mean() / plain[window].mean())
        print(f"seed {seed}: mean error 33-120 s {cut[window].mean():.3f} deg with the dropout, "
              f"{plain[window].mean():.3f} without: {ratios[-1]:.3f} x; at 32-34 s "
              f"{_fmt(cut[(t > 31.5) & (t < 34.5)], 2)} deg")
    print(f"dropout / none over 33-120 s: {_fmt(ratios)} (target <= 1.3)")


def cmd_step(seeds, args):
    r2 = 2 ** 0.5
    density = [f"shared.css_noise_std={0.02 * r2}", f"truth.tam_noise_std={300e-9 * r2}",
               f"filter.tam_noise_std={300e-9 * r2}", f"truth.gyro_noise_std={1e-4 * r2}",
               f"filter.gyro_noise_std={1e-4 * r2}"]
    for correction in ("model4", "ar"):
        one, half, same = [], [], []
        for seed in seeds:
            one.append(_series(correction, seed, 1000.0)[1].mean())
            half.append(_series(correction, seed, 1000.0, step=0.5)[1].mean())
            same.append(_series(correction, seed, 1000.0, step=0.5, extra=density)[1].mean())
        print(f"paper-attitude-{correction}, TAM+CSS EKF, first 1000 s [deg]: 1 s {np.mean(one):.3f}"
              f" ({_fmt(one)}); 0.5 s {np.mean(half):.3f} ({_fmt(half)}) = "
              f"{np.mean(half) / np.mean(one):.3f} x; 0.5 s with the same noise density (sensor "
              f"noise per sample x sqrt 2) {np.mean(same):.3f} ({_fmt(same)}) = "
              f"{np.mean(same) / np.mean(one):.3f} x")


def _window(stop):
    return (stop * 2.0 / 3.0, stop)


def cmd_miscal(seeds, args):
    stop = args.stop_time or 18000.0
    table = miscal_table(seeds, window=_window(stop), stop_time=stop,
                         modes=tuple(args.modes.split(",")), keep_dir=args.keep_dir)
    perfect = table["perfect"]["mean_deg"]
    print(f"TAM+CSS EKF, mean error over {_window(stop)} s [deg], seeds {list(seeds)}; "
          "calibration RMS over the photodiodes at the end")
    for row, v in table.items():
        line = (f"{row:16s} {v['mean_deg']:.3f} ({_fmt(v['per_seed'])}) = "
                f"{v['mean_deg'] / perfect:.2f} x perfect")
        if "scale_rms" in v:
            line += (f"; scale {100 * v['scale_rms']:.2f} % ({_fmt(100 * np.array(v['scale_rms_per_seed']), 2)})"
                     f", bias {1e3 * v['bias_rms']:.2f} mA ({_fmt(1e3 * np.array(v['bias_rms_per_seed']), 2)})"
                     f", normal {v['normal_rms_deg']:.2f} deg ({_fmt(v['normal_rms_deg_per_seed'], 2)})")
        print(line, flush=True)


def cmd_ar_miscal(seeds, args):
    stop = args.stop_time or 18000.0
    table = ar_miscal_table(seeds, window=_window(stop), stop_time=stop,
                            rows={"perfect", *args.rows.split(",")}, runner=lambda sc, name, seed:
                            _kept_or_run(sc, name, seed, args.keep_dir))
    base = table["perfect"]["rms_A"]
    print(f"paper-attitude-ar, RMS norm of the AR albedo vector error over {_window(stop)} s [A], "
          f"seeds {list(seeds)}")
    for row, v in table.items():
        print(f"{row:14s} {v['rms_A']:.4f} ({_fmt(v['per_seed'], 4)}) = {v['rms_A'] / base:.2f} x "
              f"perfect; filter {v['filter_deg']:.3f} deg")


def _kept_or_run(sc, name, seed, keep_dir):
    """The log of ``sc`` run as ``name``: read from ``keep_dir`` when a complete one is kept
    there (the same scenario, seed and parameters), else run (and kept there when given)."""
    if keep_dir:
        path = os.path.join(keep_dir, _log_name(name, seed, []))
        if os.path.exists(path):
            log = read_log(path)
            end = log.instance("truth")["time"][-1]
            if abs(end - sc.stop_time) < 0.5 * sc.step_size:        # the same run's length
                return log
            print(f"({path} ends at {end:g} s, not {sc.stop_time:g} s: run again)")
    sc.scene = False                      # read for its numbers only
    return _run(name, seed, [], scenario=sc, keep_dir=keep_dir)


def cmd_nees(seeds, args):
    from cosim.analysis.replay import nees_series
    stop = args.stop_time or 18000.0
    overrides = dict(_replay_setting(text) for text in args.replay_set)
    if overrides:
        print(f"the logged runs replayed open loop with the filter's {overrides}")
    series, n, dims = {}, None, None
    for seed in seeds:
        sc = miscal_scenario("miscal", seed=seed, stop_time=stop, calibrate="full")
        log = _kept_or_run(sc, f"{sc.name}-full", seed, args.keep_dir)
        t, nees, dims = nees_series(log, every=args.every, blocks=True, overrides=overrides)
        del log
        for name, v in nees.items():
            series.setdefault(name, []).append(v)
        print(f"seed {seed}: mean NEES over t > 100 s " + ", ".join(
            f"{name} {v[t > 100].mean():.1f} ({dims[name]})" for name, v in nees.items()),
            flush=True)
    runs = len(seeds)
    start, _ = _window(stop)
    for name, per in series.items():
        n = dims[name]
        lo, hi = chi2.ppf([0.025, 0.975], n * runs) / runs
        label = f"full state ({n} states)" if name == "full" else f"{name} block ({n})"
        # the window (the last third of the run) and the whole run after 100 s
        for window, keep in ((f"{start:g}-{stop:g} s", t >= start), ("t > 100 s", t > 100.0)):
            late = np.array(per)[:, keep].mean(axis=0)
            inside = float(np.mean((late > lo) & (late < hi)))
            print(f"{label}, {runs} seeds, {window}: NEES averaged over the seeds, mean "
                  f"{late.mean():.1f}; 95 % bounds {lo:.1f} .. {hi:.1f}; inside at "
                  f"{100 * inside:.0f} % of the samples (every {args.every} steps)")


def _replay_setting(text):
    """("name", float) of a --replay-set NAME=VALUE."""
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name.strip().removeprefix("filter."), float(value)
    except ValueError:
        raise SystemExit(f"--replay-set {text!r}: write NAME=NUMBER, e.g. bias_rw_std=0") from None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("table5", "dropout", "step", "miscal", "ar-miscal",
                                         "nees"))
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--stop-time", type=float, default=None)
    parser.add_argument("--every", type=int, default=60, help="nees: every this many steps")
    parser.add_argument("--modes", default="none,bias,full", help="miscal: the calibrate modes")
    parser.add_argument("--keep-dir", default=None,
                        help="miscal, ar-miscal, nees: keep the runs' logs in this folder "
                        "(ar-miscal and nees read a complete log kept there instead of running "
                        "it again)")
    parser.add_argument("--replay-set", action="append", default=[], metavar="NAME=VALUE",
                        help="nees: replay the logged runs with this filter parameter changed "
                        "(open loop: the logged inputs, no check against the log; repeatable)")
    parser.add_argument("--rows", default="perfect,calibrated,uncalibrated",
                        help="ar-miscal: the rows (perfect is the baseline, always run)")
    args = parser.parse_args()
    maps_or_exit("benchmarks/estimator_targets.py")
    seeds = tuple(int(s) for s in args.seeds.split(","))
    t0 = time.perf_counter()
    {"table5": cmd_table5, "dropout": cmd_dropout, "step": cmd_step, "miscal": cmd_miscal,
     "ar-miscal": cmd_ar_miscal, "nees": cmd_nees}[args.what](seeds, args)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
