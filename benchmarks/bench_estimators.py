"""Per-step cost of the estimator cores. Targets: the photodiode path's EKF <= 100 us (24
photodiodes) and SVD <= 150 us, the AR estimator per photodiode <= 40 us; the summed-vector
path's filter <= 100 us, AR <= 30 us; the EKF with the albedo in its measurement model <= 1 ms;
the EKF calibrating every photodiode (calibrate = full: 102 states) <= 300 us.

    python benchmarks/bench_estimators.py [--baseline ../main] [--only TEXT]

Inputs are a realistic sunlit sample (24 photodiodes), passed as the FMUs pass them (lists of
floats), with measurements close to the model (every filter update is taken, checked) and a still
spacecraft, so that the estimate stays where the measurements are. Each line: the best and the
median of 11 repeats of 2000 steps; the verdict is on the best (this machine is shared, and the
same code varies by 30 % from minute to minute).

``--baseline DIR``: another checkout's estimators (its ``fmus`` package, imported under a private
name from a copy) timed in the same process, each repeat alternating with this checkout's, so
that both see the same load; the line then adds the baseline's best and this checkout's best over
it. ``--only TEXT``: the rows whose name contains TEXT. ``--reference ROW`` (with ``--baseline``):
a row the baseline does not have (the calibrating filter, issue 23) is timed alternating with the
baseline's row ROW instead, and the line gives that ratio, marked ``*``: the targets were set on a
machine where the baseline's rows had known times, so such a ratio carries a target across
machines (docs/photodiodes.md, the calibrating filter's step).
"""

import argparse
import importlib
import os
import shutil

import numpy as np

from timing import alternating as _alternating, baseline_copy, per_step_spread as per_step

STEPS, REPEATS = 2000, 11


def _package(name):
    """The modules a row uses, from the package ``name`` (``fmus`` or a baseline's copy)."""
    def m(path):
        return importlib.import_module(f"{name}.{path}")
    return {"Constellation": m("css_albedo.constellation").Constellation,
            "ar": m("estimators.ar"), "AttitudeFilterCore": m("estimators.attitude_filter")
            .AttitudeFilterCore, "css_model": m("estimators.css_model"),
            "mrp_rotate": m("common.attitude").mrp_rotate, "onboard": m("estimators.onboard_albedo")}


def rows(pkg):
    """[(name, step function, target [us])] with this package's cores, set up and checked."""
    c = pkg["Constellation"].default()
    ar, css_model, mrp_rotate = pkg["ar"], pkg["css_model"], pkg["mrp_rotate"]
    Filter = pkg["AttitudeFilterCore"]
    # inputs as the FMUs pass them: lists of Python floats
    s_N = (np.array([0.6, 0.7, 0.38]) / np.linalg.norm([0.6, 0.7, 0.38])).tolist()
    sigma = [0.1, 0.2, 0.3]
    omega = [0.05, -0.03, 0.02]
    y = (np.array(css_model.predicted_vector(c, mrp_rotate(sigma, s_N))) + 0.1).tolist()
    r = [7.1e6 * s_N[0], 7.1e6 * s_N[1], 7.1e6 * s_N[2]]
    out = []
    for frame in ("inertial", "body"):
        # as in paper-attitude-ar: the filter's attitude, one step old, carried forward
        est = ar.AlbedoEstimatorCore(c, frame=frame, attitude_lag=1.0)
        out.append((f"AR albedo estimator, {frame} frame",
                    lambda k, est=est: est.step(y, sigma, s_N, 1.0, 1.496e11, r, omega), 30))
    s_B = mrp_rotate(sigma, s_N)
    currents = [v + 0.01 for v in css_model.direct_currents(c, s_B, 1.0)]
    pd = ar.PhotodiodeAlbedoCore(c, attitude_lag=1.0)
    out.append(("AR albedo estimator, per photodiode", lambda k: pd.step(
        currents, sigma, s_N, 1.0, 1.496e11, r, omega, (1e-6, 1e-6, 1e-6)), 40))
    model = ar.AlbedoEstimatorCore(c, mode="model")
    out.append(("model-driven albedo KF", lambda k: model.step(
        y, sigma, s_N, 1.0, 1.496e11, r, albedo_model_B=[0.1, 0.0, 0.0]), 30))
    # measurements consistent with the attitude (small errors), so that every update is taken
    B_N = [1e-5, 2e-5, 3e-5]
    B_meas = (np.array(mrp_rotate(sigma, B_N)) + 1e-7).tolist()
    y_meas = (np.array(css_model.predicted_vector(c, mrp_rotate(sigma, s_N))) + 0.01).tolist()
    w = [0.0, 0.0, 0.0]                   # a still spacecraft: the estimate stays at the truth
    I_meas = [v + 0.001 for v in css_model.direct_currents(c, s_B, 1.0)]
    I_alb = [0.0] * len(c)
    I_cal, I_none = list(I_meas), list(I_alb)
    filters = []
    for path, path_target in (("photodiodes", 150), ("vector", 100)):
        for method in ("ekf", "svd_ekf", "svd"):
            target = 100 if (path, method) == ("photodiodes", "ekf") else path_target
            for sensors in (("tam_css", "css") if method == "ekf" else ("tam_css",)):
                flt = Filter(c, method=method, sensors=sensors, seed=1, init_error_deg=0.5,
                             css_measurement=path)
                flt.start(sigma, w)
                filters.append((flt, f"attitude filter {method} {sensors} {path}",
                                path == "photodiodes" and method == "ekf", 3))
                out.append((f"attitude filter {method} {sensors} {path}",
                            lambda k, flt=flt: flt.step(1.0, w, y_meas, B_meas, s_N, B_N, 1.0,
                                                        1.496e11, currents=I_meas,
                                                        albedo_currents=I_alb), target))
    # the CSS-only EKF with the albedo in its model (onboard Table 1 lookup, 3 deg cells): the
    # spacecraft over the sunlit ground, 730 km up
    onboard = pkg["onboard"].OnboardAlbedo(c, pkg["onboard"].onboard_map("lookup", 3.0))
    r_low = [7.101e6 * v for v in s_N]
    I_alb_low, _ = onboard.currents(sigma, r_low, [1.496e11 * v for v in s_N], 0.0,
                                    jacobian=False)
    I_low = [v + a for v, a in zip(css_model.direct_currents(c, s_B, 1.0), I_alb_low.tolist())]
    for method, sensors in (("ekf", "css"), ("ekf", "tam_css"), ("mekf", "css")):
        flt = Filter(c, method=method, sensors=sensors, seed=1, init_error_deg=0.5,
                     onboard=onboard)
        flt.start(sigma, w)
        filters.append((flt, f"attitude filter {method} {sensors} albedo in model", True, 10))
        out.append((f"attitude filter {method} {sensors} albedo in model",
                    lambda k, flt=flt: flt.step(1.0, w, y_meas, B_meas, s_N, B_N, 1.0, 1.496e11,
                                                currents=I_low, r_BN_N=r_low, gmst=0.0), 1000))
    # last: the calibrating filter sets the process's BLAS to one thread (fmus.estimators.blas)
    try:
        flt = Filter(c, method="ekf", sensors="tam_css", seed=1, init_error_deg=0.5,
                     calibrate="full")
    except TypeError:                     # a baseline from before calibrate (issue 23)
        return out, filters
    flt.start(sigma, w)
    filters.append((flt, "attitude filter ekf tam_css calibrate full (102 states)", True, 3))
    out.append((filters[-1][1],
                lambda k: flt.step(1.0, w, y_meas, B_meas, s_N, B_N, 1.0, 1.496e11,
                                   currents=I_cal, albedo_currents=I_none), 300))
    return out, filters


def check(filters, timed):
    """Every timed update was taken (the benchmark would not time the update otherwise)."""
    for flt, name, photodiodes, least in filters:
        if name not in timed:
            continue
        if flt.rejected or flt.css_rejected:
            raise RuntimeError(f"{name}: {flt.rejected} updates refused: the benchmark would "
                               "not time the update")
        if photodiodes and flt.css_used < least:
            raise RuntimeError(f"{name}: only {flt.css_used} photodiodes used")


def baseline_package(checkout):
    """Import ``checkout``/fmus as a private package (a copy under a temporary folder)."""
    _, where = baseline_copy(checkout, "bench_estimators_")
    return _package("fmus_baseline"), where


def alternating(func_a, func_b, steps=STEPS, repeats=REPEATS):
    """(best, median) [us] of each of two step functions, their repeats alternating."""
    return _alternating(func_a, func_b, steps, repeats)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="another checkout (its fmus package is timed too)")
    parser.add_argument("--only", default="", help="only the rows whose name contains this")
    parser.add_argument("--reference", help="with --baseline: the baseline's row that a row it "
                        "lacks is timed against")
    args = parser.parse_args()
    if args.reference and not args.baseline:
        parser.error("--reference needs --baseline")
    ours, ours_filters = rows(_package("fmus"))
    theirs, folder = (None, None)
    if args.baseline:
        pkg, folder = baseline_package(os.path.abspath(args.baseline))
        theirs, theirs_filters = rows(pkg)
        theirs = {name: func for name, func, _ in theirs}
        if args.reference and args.reference not in theirs:
            parser.error(f"--reference {args.reference!r}: the baseline has no such row; its "
                         f"rows: {', '.join(sorted(theirs))}")
    results = []
    try:
        for name, func, target in ours:
            if args.only not in name:
                continue
            if theirs is not None and name not in theirs and args.reference:
                mine, base = alternating(func, theirs[args.reference])
                results.append((name, mine, base, target, True))
            elif theirs is None or name not in theirs:
                results.append((name, per_step(func, STEPS, REPEATS), None, target, False))
            else:
                mine, base = alternating(func, theirs[name])
                results.append((name, mine, base, target, False))
        timed = {r[0] for r in results}
        check(ours_filters, timed)
        if theirs is not None:
            check(theirs_filters, timed | {args.reference} if args.reference else timed)
    finally:
        if folder:
            shutil.rmtree(folder, ignore_errors=True)
    width = max(len(r[0]) for r in results) + 2
    extra = "  baseline  ratio" if theirs is not None else ""
    print(f"{'what':<{width}}  best us  median  target{extra}")
    for name, (best, median), base, target, referenced in results:
        label = name + (" *" if referenced else "")
        line = (f"{label:<{width}}  {best:7.1f}  {median:6.1f}  {target:6d}  "
                f"{'ok  ' if best <= target else 'OVER'}")
        if base is not None:
            line += f"  {base[0]:7.1f}  {best / base[0]:5.2f}"
        print(line)
    if any(r[4] for r in results):
        print(f"* against the baseline's row {args.reference!r}, alternating")


if __name__ == "__main__":
    main()
