"""Why a calibration target of issue 23 is met or not, from kept logs of paper-attitude-miscal
(``estimator_targets.py miscal|nees --keep-dir DIR``): per photodiode, how often the sun lit it
and how long it was in eclipse, its calibration errors at the end against the filter's own
1-sigma, and (``--nees``) the NEES of the replayed filter split by block (attitude, gyro bias,
the photodiodes' bias, scale and tilts) against each block's 95 % bounds.

    python benchmarks/calibration_diagnostics.py LOG.mcap [LOG.mcap ...] [--nees] [--every 60]
"""

import argparse
import numpy as np
from scipy.stats import chi2

from cosim.analysis import evaluate
from cosim.analysis.replay import nees_series
from cosim.runtime.mcapread import read_log
from fmus.css_albedo.constellation import Constellation


def per_photodiode(log):
    """{name: (k,) array}: lit and eclipse sample counts, final errors and 1-sigma."""
    css, orbit, filt = log.instance("css"), log.instance("orbit"), log.instance("filter")
    k = css["scale_true"].shape[1]
    n_true = css["normals_true_B"][-1].reshape(k, 3)
    cos_fov = Constellation.default().cos_fov
    cosine = css["sHat_B"] @ n_true.T                       # (steps, k)
    shadow = orbit["shadow"].reshape(-1)[:cosine.shape[0]]
    lit = (cosine > cos_fov) & (shadow[:, None] > 0.05)
    n_est = filt["css_normals_est_B"][-1].reshape(k, 3)
    return {"lit": lit.sum(axis=0), "eclipse": np.full(k, int(np.sum(shadow <= 0.0))),
            "bias_err_mA": 1e3 * (filt["css_bias_est"][-1] - css["bias_true"][-1]),
            "bias_std_mA": 1e3 * filt["css_bias_std"][-1],
            "scale_err_pc": 100 * (filt["css_scale_est"][-1] - css["scale_true"][-1]),
            "scale_std_pc": 100 * filt["css_scale_std"][-1],
            "normal_err_deg": np.degrees(np.arccos(np.clip(np.sum(n_est * n_true, axis=1), -1, 1))),
            "normal_std_deg": np.degrees(filt["css_normal_std"][-1])}


def logged_nees(log, after=100.0, every=60):
    """{block: (mean normalised squared error over the samples, its dimension)} from the log
    alone (no replay): the attitude with its logged 3 x 3 MRP covariance; the gyro bias, the
    photodiodes' bias and scale on their logged variances (correlations left out); the normal
    as 2 angle^2 / (var c1 + var c2) per photodiode (2 degrees of freedom each). Every
    ``every`` steps after ``after`` [s]."""
    tru, filt, css = log.instance("truth"), log.instance("filter"), log.instance("css")
    n = min(len(tru["time"]), len(filt["time"]))
    pick = np.flatnonzero(filt["time"][:n] > after)[::every]
    sig_t, sig_e = tru["sigma_BN"][pick], filt["sigma_BN_est"][pick]
    shadow = -sig_t / np.sum(sig_t * sig_t, axis=1, keepdims=True)
    flip = np.linalg.norm(sig_e - shadow, axis=1) < np.linalg.norm(sig_e - sig_t, axis=1)
    sig_t[flip] = shadow[flip]
    e = sig_e - sig_t
    d, o = filt["P_sigma_diag"][pick], filt["P_sigma_offdiag"][pick]
    P = np.zeros((pick.size, 3, 3))
    P[:, [0, 1, 2], [0, 1, 2]] = d
    for j, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
        P[:, a, b] = P[:, b, a] = o[:, j]
    att = np.einsum("ni,ni->n", e, np.linalg.solve(P, e[:, :, None])[:, :, 0])
    gb = np.sum((filt["gyro_bias_est_B"][pick] - tru["gyro_bias_true_B"][pick]) ** 2
                / filt["P_bias_diag"][pick], axis=1)
    k = css["scale_true"].shape[1]
    b = np.sum(((filt["css_bias_est"][pick] - css["bias_true"][pick]) / filt["css_bias_std"][pick])
               ** 2, axis=1)
    sc = np.sum(((filt["css_scale_est"][pick] - css["scale_true"][pick])
                 / filt["css_scale_std"][pick]) ** 2, axis=1)
    n_est = filt["css_normals_est_B"][pick].reshape(-1, k, 3)
    n_true = css["normals_true_B"][pick].reshape(-1, k, 3)
    ang = np.arccos(np.clip(np.sum(n_est * n_true, axis=2), -1.0, 1.0))
    nn = np.sum(2.0 * ang ** 2 / filt["css_normal_std"][pick] ** 2, axis=1)
    return {"attitude": (att.mean(), 3), "gyro bias": (gb.mean(), 3), "pd bias": (b.mean(), k),
            "pd scale": (sc.mean(), k), "pd normals": (nn.mean(), 2 * k)}


def print_photodiodes(path, log):
    d = per_photodiode(log)
    c = evaluate.calibration_errors(log)
    t = c["time"]
    print(f"{path}")
    for when in (1000.0, 6000.0, 12000.0, 18000.0):
        i = min(int(np.searchsorted(t, when - 1e-9)), t.size - 1)
        print(f"  t={t[i]:7.0f} s: RMS scale {100 * c['scale_rms'][i]:.2f} % (sigma "
              f"{100 * c['scale_sigma_rms'][i]:.2f}), bias {1e3 * c['bias_rms'][i]:.2f} mA (sigma "
              f"{1e3 * c['bias_sigma_rms'][i]:.2f}), normal {c['normal_rms_deg'][i]:.2f} deg "
              f"(sigma {c['normal_sigma_rms_deg'][i]:.2f})")
    print("  from the log (diagonal, no replay), mean normalised squared error per block / its "
          "dimension: " + ", ".join(f"{name} {v:.1f}/{dim}" for name, (v, dim) in
                                   logged_nees(log).items()))
    print(f"  eclipse samples {d['eclipse'][0]}; per photodiode: lit samples, bias err/sigma "
          "[mA], scale err/sigma [%], normal err/sigma [deg]")
    for i in range(d["lit"].size):
        print(f"  pd{i + 1:2d} lit {d['lit'][i]:5d}  bias {d['bias_err_mA'][i]:+6.2f}/"
              f"{d['bias_std_mA'][i]:.2f}  scale {d['scale_err_pc'][i]:+6.2f}/"
              f"{d['scale_std_pc'][i]:.2f}  normal {d['normal_err_deg'][i]:5.2f}/"
              f"{d['normal_std_deg'][i]:.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+")
    parser.add_argument("--nees", action="store_true")
    parser.add_argument("--every", type=int, default=60)
    args = parser.parse_args()
    per_block = {}
    for path in args.logs:
        log = read_log(path)
        print_photodiodes(path, log)
        if args.nees:
            times, nees, dims = nees_series(log, every=args.every, blocks=True)
            late = times > 100.0
            for name, v in nees.items():
                per_block.setdefault(name, []).append(v[late])
            print("  mean NEES t > 100 s: " + ", ".join(
                f"{name} {v[late].mean():.1f}" for name, v in nees.items()))
    if args.nees:
        runs = len(args.logs)
        print(f"NEES averaged over {runs} runs, each block against its 95 % bounds:")
        for name, series in per_block.items():
            avg = np.mean(series, axis=0)
            lo, hi = chi2.ppf([0.025, 0.975], dims[name] * runs) / runs
            inside = np.mean((avg > lo) & (avg < hi))
            print(f"  {name:12s} ({dims[name]:3d}) mean {avg.mean():7.1f}, 95 % bounds {lo:.1f} .. "
                  f"{hi:.1f}, inside at {100 * inside:.0f} % (per run "
                  f"{', '.join(f'{s.mean():.1f}' for s in series)})")
    return 0


if __name__ == "__main__":
    main()
