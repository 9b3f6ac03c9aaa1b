"""Measure the onboard albedo model's error against the reference albedo, for the attitude filter's
``albedo_in_model`` noise parameters.

    python examples/identify_onboard_albedo.py [--seed N] [--stop-time S] [--onboard lookup]

Runs paper-attitude-model4 (the CSS see CERES 2018 clear sky, 1 x 1) and evaluates the onboard
model (:class:`fmus.estimators.onboard_albedo.OnboardAlbedo`, its default grid) at the true
attitude along the logged trajectory. Prints, over the samples where the onboard model gives a
photodiode at least 0.005 A of albedo:

- the scale that fits the reference best (least squares over all such samples);
- the relative error of each photodiode's onboard current after that scale, its RMS and its
  step-to-step correlation rho, and the white-noise equivalent rel * sqrt((1 + rho) / (1 - rho))
  (an error that persists over about 1 / (1 - rho) steps weighs like (1 + rho) / (1 - rho) times
  its variance of white noise); after each window's own scale (what the scale state leaves) its
  RMS is the filter's ``albedo_model_rel_std``, and the correlation time of the AR(1) error with
  the same white-noise equivalent 1 + 2 sum_k rho_k (its autocorrelations summed up to the
  first that is not positive) its ``albedo_model_tau``;
- the scale fitted over each window of 100 sunlit samples, and the spread of its change from
  window to window over sqrt(100 s): the filter's ``albedo_scale_rw_std``; the spread of the
  window scales about 1 bounds ``albedo_scale_std0``.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim import run_scenario                                               # noqa: E402
from cosim.analysis.reproduce import maps_or_exit                     # noqa: E402
from fmus.css_albedo.constellation import Constellation                          # noqa: E402
from fmus.estimators.onboard_albedo import OnboardAlbedo, onboard_map          # noqa: E402

FLOOR = 0.005          # [A] onboard currents below this are left out of the relative errors
WINDOW = 100           # samples per fitted scale


def integrated_tau(e, lags=600):
    """[s] the correlation time of the AR(1) error whose white-noise equivalent equals the
    series' own, 1 + 2 sum_k rho_k (the autocorrelations of e (n, k), NaN where missing, pooled
    over the columns, summed up to the first that is not positive), at 1-s steps."""
    total = 1.0
    for lag in range(1, lags + 1):
        a, b = e[lag:], e[:-lag]
        keep = np.isfinite(a) & np.isfinite(b)
        x, y = a[keep], b[keep]
        r = float((x * y).sum() / np.sqrt((x * x).sum() * (y * y).sum())) if x.size else 0.0
        if r <= 0.0:
            break
        total += 2.0 * r
    r = (total - 1.0) / (total + 1.0)
    return -1.0 / np.log(r)


def onboard_along(log, model, grid_deg):
    """(reference (n, k), onboard (n, k)) albedo currents [A] along the log, at the truth."""
    css, truth, orbit = log.instance("css"), log.instance("truth"), log.instance("orbit")
    onboard = OnboardAlbedo(Constellation.default(), onboard_map(model, grid_deg))
    ref, est = [], []
    for k in range(len(css["time"])):
        if orbit["shadow"][k] < 0.05:
            continue
        I, _ = onboard.currents(truth["sigma_BN"][k], orbit["r_BN_N"][k], orbit["r_SN_N"][k],
                                orbit["gmst"][k], jacobian=False)
        ref.append(css["I_albedo"][k])
        est.append(I)
    return np.array(ref), np.array(est)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--stop-time", type=float, default=6000.0)
    parser.add_argument("--onboard", default="lookup", choices=("lookup", "constant"))
    parser.add_argument("--grid-deg", type=float, default=3.0)
    args = parser.parse_args()
    maps_or_exit("examples/identify_onboard_albedo.py")
    log = run_scenario("paper-attitude-model4", seed=args.seed, stop_time=args.stop_time)
    ref, est = onboard_along(log, args.onboard, args.grid_deg)
    scale = float((ref * est).sum() / (est * est).sum())
    mask = est > FLOOR
    rel = np.where(mask, (ref - scale * est) / np.where(mask, scale * est, 1.0), np.nan)
    both = mask[1:] & mask[:-1]
    a, b = rel[1:][both], rel[:-1][both]
    rho = float(np.corrcoef(a, b)[0, 1])
    rms = float(np.sqrt(np.nanmean(rel ** 2)))
    white = rms * np.sqrt((1.0 + rho) / (1.0 - rho))
    n_win = len(est) // WINDOW
    scales = np.array([(ref[i * WINDOW:(i + 1) * WINDOW] * est[i * WINDOW:(i + 1) * WINDOW]).sum()
                       / max(1e-30, (est[i * WINDOW:(i + 1) * WINDOW] ** 2).sum())
                       for i in range(n_win)])
    scales = scales[np.isfinite(scales) & (scales > 0)]
    rw = float(np.std(np.diff(scales)) / np.sqrt(WINDOW)) if scales.size > 2 else float("nan")
    # what the scale state leaves: the error after each window's own scale
    local = np.full(len(est), np.nan)
    for i in range(n_win):
        sl = slice(i * WINDOW, (i + 1) * WINDOW)
        e = est[sl]
        local[sl] = (ref[sl] * e).sum() / max(1e-30, (e * e).sum())
    ok = np.isfinite(local) & (local > 0)
    rel_w = np.where(mask & ok[:, None], (ref - local[:, None] * est)
                     / np.where(mask, local[:, None] * est, 1.0), np.nan)
    a_w, b_w = rel_w[1:][both], rel_w[:-1][both]
    keep = np.isfinite(a_w) & np.isfinite(b_w)
    rho_w = float(np.corrcoef(a_w[keep], b_w[keep])[0, 1])
    rms_w = float(np.sqrt(np.nanmean(rel_w ** 2)))
    white_w = rms_w * np.sqrt((1.0 + rho_w) / (1.0 - rho_w))
    # the photodiodes share the ground they see: the mean correlation between the errors of two
    # photodiodes at the same instant, and the mean count m of photodiodes the albedo reaches;
    # m such errors inform like m / (1 + (m - 1) c) independent ones
    pairs, m_seen = [], []
    for row in rel_w:
        v = row[np.isfinite(row)]
        if v.size >= 2:
            m_seen.append(v.size)
            pairs.append(((v.sum() ** 2 - (v * v).sum()) / (v.size * (v.size - 1)), (v * v).mean()))
    cov_pairs, var_own = np.mean(pairs, axis=0)
    c = float(cov_pairs / var_own)
    m = float(np.mean(m_seen))
    shared = white_w * np.sqrt(1.0 + (m - 1.0) * max(c, 0.0))
    print(f"onboard {args.onboard} ({args.grid_deg:g} deg) vs the reference, paper-attitude-model4 "
          f"seed {args.seed}, {args.stop_time:g} s, {len(est)} sunlit samples")
    print(f"best global scale                  {scale:.3f}")
    print(f"relative error after it, RMS       {rms:.3f}  (samples with onboard >= {FLOOR} A: "
          f"{int(mask.sum())})")
    print(f"its step-to-step correlation rho   {rho:.3f}")
    print(f"white-noise equivalent             {white:.3f}")
    print(f"after each window's own scale: RMS {rms_w:.3f}, rho {rho_w:.3f}, white-noise "
          f"equivalent {white_w:.3f}")
    print(f"correlation between photodiodes    {c:.3f} over {m:.1f} photodiodes the albedo reaches:"
          f" {white_w:.3f} x sqrt(1 + (m - 1) c) = {shared:.3f}")
    print(f"-> albedo_model_rel_std {rms_w:.3f}, albedo_model_tau {integrated_tau(rel_w):.1f} s "
          f"(the integrated autocorrelation; -1 s / ln(rho) = {-1.0 / np.log(rho_w):.1f} s)")
    print(f"window scales ({WINDOW} samples)       mean {scales.mean():.3f}, std "
          f"{scales.std():.3f}, range {scales.min():.3f}..{scales.max():.3f}")
    print(f"window-to-window change / sqrt(s)  {rw:.2e} /s^0.5  -> albedo_scale_rw_std")


if __name__ == "__main__":
    main()
