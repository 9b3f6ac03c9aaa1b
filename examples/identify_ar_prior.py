"""Identify the per-photodiode AR estimator's prior (trend, q) by maximum likelihood.

    python examples/identify_ar_prior.py [--seed N]

Runs the paper's albedo scenario (star-tracker attitude, 2018-03-01) through the co-simulation,
then replays its logged photodiode currents and star-tracker attitude through
:class:`fmus.estimators.ar.PhotodiodeAlbedoCore` on a grid of (trend, q) and prints the one whose
innovations make the readings most likely (the smallest sum of e^2 / S + ln S). Only what an
onboard system has enters: the measured currents and the measured attitude, never the truth's
albedo. The defaults of the estimator are this script's answer for seed 1.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim import run_scenario                            # noqa: E402
from fmus.css_albedo.constellation import Constellation       # noqa: E402
from fmus.estimators.ar import PhotodiodeAlbedoCore           # noqa: E402

TRENDS = (0.9, 0.94, 0.97, 0.98, 0.99, 0.995)
QS = tuple(float(q) for q in np.logspace(-8, -5, 7))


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
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    log = run_scenario("paper-albedo", seed=args.seed)
    table = {(t, q): replay(log, trend=t, q=q) for t in TRENDS for q in QS}
    best = min(table, key=table.get)
    print(f"paper-albedo seed {args.seed}: 2 x negative log-likelihood (relative to the best)")
    print("trend  " + "  ".join(f"q={q:.1e}" for q in QS))
    for t in TRENDS:
        print(f"{t:5.3f}  " + "  ".join(f"{table[t, q] - table[best]:9.0f}" for q in QS))
    print(f"maximum likelihood: trend {best[0]}, q {best[1]:.1e} A^2")


if __name__ == "__main__":
    main()
