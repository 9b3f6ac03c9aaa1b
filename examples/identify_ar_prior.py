"""Identify the per-photodiode AR estimator's prior (trend_tau, rate_std) by maximum likelihood.

    python examples/identify_ar_prior.py [--seed N] [--stop-time S]

Runs the paper's albedo scenario (star-tracker attitude, 2018-03-01) through the co-simulation on
a seed the tables do not score (default 11), then replays its logged photodiode currents and
star-tracker attitude through :class:`fmus.estimators.ar.PhotodiodeAlbedoCore` on a grid of
(trend_tau, rate_std) and prints the one whose innovations make the readings most likely (the
smallest sum of e^2 / S + ln S). Only what an onboard system has enters: the measured currents
and the measured attitude, never the truth's albedo. (The estimator's defaults come from the
reference currents' step changes instead, examples/identify_filter_constants.py; docs/photodiodes.md
compares the two.)
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim import run_scenario                            # noqa: E402
from cosim.analysis.reproduce import maps_or_exit                     # noqa: E402
from fmus.css_albedo.constellation import Constellation       # noqa: E402
from fmus.estimators.ar import PhotodiodeAlbedoCore           # noqa: E402

TAUS = (5.0, 10.0, 17.5, 33.0, 50.0, 100.0, 200.0)               # [s]
RATES = tuple(float(r) for r in np.logspace(-4, -2, 7))            # [A/s]


def replay(log, **kwargs):
    """2 x negative log-likelihood of the logged readings under the estimator with ``kwargs``."""
    css, truth, orbit = log.instance("css"), log.instance("truth"), log.instance("orbit")
    core = PhotodiodeAlbedoCore(Constellation.default(), likelihood=True, **kwargs)
    for k in range(1, len(css["time"])):
        core.step(css["I"][k].tolist(), truth["sigma_BN_meas"][k].tolist(),
                  orbit["sHat_N"][k].tolist(), orbit["shadow"][k], orbit["sun_distance"][k],
                  orbit["r_BN_N"][k].tolist())
    return core.neg_log_likelihood


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--stop-time", type=float, default=1000.0)
    args = parser.parse_args()
    maps_or_exit("examples/identify_ar_prior.py")
    log = run_scenario("paper-albedo", seed=args.seed, stop_time=args.stop_time)
    table = {(t, r): replay(log, trend_tau=t, rate_std=r) for t in TAUS for r in RATES}
    best = min(table, key=table.get)
    print(f"paper-albedo seed {args.seed}, {args.stop_time:g} s: 2 x negative log-likelihood "
          "(relative to the best)")
    print("tau [s]  " + "  ".join(f"r={r:.1e}" for r in RATES))
    for t in TAUS:
        print(f"{t:7.1f}  " + "  ".join(f"{table[t, r] - table[best]:9.0f}" for r in RATES))
    print(f"maximum likelihood: trend_tau {best[0]:g} s, rate_std {best[1]:.1e} A/s")


if __name__ == "__main__":
    main()
