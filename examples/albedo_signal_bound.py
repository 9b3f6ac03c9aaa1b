"""How well can the albedo show the rotation about the sun line? A bound along the paper
trajectory, for the CSS-only filter with the albedo in its model.

    python examples/albedo_signal_bound.py [--seeds 1,2,3] [--init-deg 5]

Runs paper-attitude-model4 for each seed (CSS only) and replays its logged gyro and photodiode
currents through the multiplicative EKF with the albedo in its model, with two idealisations no
real filter has: the onboard albedo model is the truth's own map (CERES 2018 clear sky on 1 deg
cells, a 1 deg field-of-view edge, its error taken as 5 % of the current, its scale known to 1 %),
and every Jacobian is taken at the true attitude (after each step the estimate is put back on the
truth, the covariance kept). The covariance is then the linearised posterior of the measurements
themselves from the filter's 5 deg (1 sigma) start, the information there is to have.
``--onboard lookup``: the Table 1 lookup onboard with the filter's default noise parameters, the
information the filter's own model of its onboard error lets it take. Printed per
seed: the 1-sigma about the sun line at 100 s and at 1000 s, and the mean over the first 1000 s
of sqrt(2 / pi) sigma, the mean |error| of an unbiased estimator that reached that posterior at
every instant.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim import run_scenario                                               # noqa: E402
from cosim.analysis.reproduce import maps_or_exit                     # noqa: E402
from fmus.common.attitude import mrp_to_dcm                                      # noqa: E402
from fmus.css_albedo.constellation import Constellation                          # noqa: E402
from fmus.estimators.attitude_filter import AttitudeFilterCore                   # noqa: E402
from fmus.estimators.onboard_albedo import OnboardAlbedo, onboard_map          # noqa: E402

TRUTH_MAP = "Earth_ALB_2018_CERES_Clear_1x1.csv"


def posterior_along(log, init_deg, onboard_name):
    """(n,) 1-sigma [deg] about the sun line of the truth-linearised MEKF along ``log``, with
    the truth's map onboard (``onboard_name`` "truth") or the Table 1 lookup and the filter's
    default noise parameters ("lookup")."""
    c = Constellation.default()
    if onboard_name == "truth":
        onboard = OnboardAlbedo(c, onboard_map("map", 1.0, map_file=TRUTH_MAP), edge_deg=1.0)
        noise = dict(albedo_model_rel_std=0.05, albedo_scale_std0=0.01, albedo_scale_rw_std=1e-5)
    else:
        onboard, noise = OnboardAlbedo(c, onboard_map("lookup", 3.0)), {}
    flt = AttitudeFilterCore(c, method="mekf", sensors="css", onboard=onboard, gate=0.0,
                             init_error_deg=init_deg, **noise)
    css, truth, orbit = log.instance("css"), log.instance("truth"), log.instance("orbit")
    flt.start(truth["sigma_BN"][0], truth["omega_meas_B"][0])
    flt.sigma = np.asarray(truth["sigma_BN"][0], dtype=float)
    flt.bias = np.asarray(truth["gyro_bias_true_B"][0], dtype=float)
    out = []
    for k in range(1, len(css["time"])):
        flt.step(1.0, truth["omega_meas_B"][k], (0.0,) * 3, (0.0,) * 3, orbit["sHat_N"][k],
                 (0.0,) * 3, orbit["shadow"][k], orbit["sun_distance"][k],
                 currents=css["I"][k].tolist(), r_BN_N=orbit["r_BN_N"][k].tolist(),
                 gmst=orbit["gmst"][k])
        flt.sigma = np.asarray(truth["sigma_BN"][k], dtype=float)      # linearise at the truth
        flt.bias = np.asarray(truth["gyro_bias_true_B"][k], dtype=float)
        flt.scale = 1.0
        s_B = mrp_to_dcm(flt.sigma) @ np.asarray(orbit["sHat_N"][k], dtype=float)
        out.append(math.degrees(math.sqrt(float(s_B @ flt.P[:3, :3] @ s_B))))
    return np.array(out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--init-deg", type=float, default=5.0)
    parser.add_argument("--stop-time", type=float, default=1000.0)
    parser.add_argument("--onboard", default="truth", choices=("truth", "lookup"))
    args = parser.parse_args()
    maps_or_exit("examples/albedo_signal_bound.py")
    means = []
    print(f"truth-linearised MEKF, onboard {args.onboard}, {args.init_deg:g} deg start (1 sigma)")
    print("seed  sigma about the sun line at 100 s, 1000 s [deg]  mean sqrt(2/pi) sigma [deg]")
    for seed in map(int, args.seeds.split(",")):
        log = run_scenario("paper-attitude-model4", seed=seed, stop_time=args.stop_time,
                           overrides=["filter.sensors=css"])
        sigma = posterior_along(log, args.init_deg, args.onboard)
        mean = float(np.mean(sigma) * math.sqrt(2.0 / math.pi))
        means.append(mean)
        print(f"{seed:4d}  {sigma[99]:6.2f} {sigma[-1]:6.2f}{'':33s}{mean:6.2f}")
    print(f"mean over the seeds: {np.mean(means):.2f} deg")


if __name__ == "__main__":
    main()
