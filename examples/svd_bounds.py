"""How well can a single-frame SVD do along the paper's attitude trajectory? (Table 5, SVD column)

    ALBEDO_COSIM_DATA=../shared/data/albedo python examples/svd_bounds.py [--seed 1]

Runs paper-attitude-model4 (EKF, so that Model 4 is evaluated near the true attitude) and then,
step by step along its logged truth, solves Wahba's problem for the logged magnetometer and a sun
direction from the CSS vector (fmus.estimators.css_model.SunFromCss) in five cases:

- the logged CSS vector, its albedo removed exactly (the noise alone, DESIGN.md's model: 2 % of
  I_max on all 24 photodiodes);
- the same geometry with fresh noise of each model: absolute on all photodiodes, absolute on the
  lit ones only, relative to each photodiode's current; and none;
- the logged CSS vector corrected by the logged Model 4 albedo (what the SVD with Model 4 sees).

Prints the mean and median attitude error of each [deg] and the mean sun-direction error.
"""

import argparse
import math
import os
import tempfile

import numpy as np

from cosim.runtime.master import run
from cosim.analysis.reproduce import maps_or_exit
from cosim.runtime.mcapread import read_log
from cosim.runtime.scenario import load
from fmus.common.attitude import dcm_to_quat, quat_to_mrp
from fmus.css_albedo.constellation import Constellation
from fmus.estimators.attitude_filter import attitude_error, wahba_svd
from fmus.estimators.css_model import SunFromCss, flux_factor


def angle_deg(a, b):
    return math.degrees(math.acos(max(-1.0, min(1.0, float(a @ b) / np.linalg.norm(a)
                                                / np.linalg.norm(b)))))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    maps_or_exit("examples/svd_bounds.py")
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "run.mcap")
        run(load("paper-attitude-model4", seed=args.seed), path, say=lambda line: None)
        log = read_log(path)
    css, model4, orbit, truth = (log.instance(n) for n in ("css", "model4", "orbit", "truth"))
    constellation = Constellation.default()
    n = constellation.normals_B
    inverse = SunFromCss(constellation)
    rng = np.random.default_rng(args.seed)
    cases = ["logged, albedo removed exactly", "absolute noise, all photodiodes",
             "absolute noise, lit photodiodes only", "relative noise", "no CSS noise",
             "logged, Model 4 correction"]
    errors = {c: [] for c in cases}
    sun_errors = {c: [] for c in cases}
    for k in range(len(css["time"])):
        shadow = orbit["shadow"][k]
        if shadow < 0.05:
            continue
        factor = flux_factor(shadow, orbit["sun_distance"][k])
        s_true = css["sHat_B"][k]
        direct = constellation.direct(s_true, shadow, orbit["sun_distance"][k])
        draw = 0.02 * rng.standard_normal(len(constellation))
        vectors = {
            cases[0]: css["y_css_B"][k] - css["albedo_B"][k],
            cases[1]: (direct + draw) @ n,
            cases[2]: (direct + draw * (direct > 0)) @ n,
            cases[3]: (direct * (1.0 + draw)) @ n,
            cases[4]: direct @ n,
            cases[5]: css["y_css_B"][k] - model4["albedo_B"][k],
        }
        b_meas, b_ref, s_ref = truth["B_meas_B"][k], orbit["B_N"][k], orbit["sHat_N"][k]
        a_tam = (np.linalg.norm(b_ref) / 300e-9) ** 2
        for case, y in vectors.items():
            s = inverse(y, factor)
            a_sun = inverse.angular_std(s, 0.02 * math.sqrt(8.0)) ** -2
            dcm, _ = wahba_svd([b_meas / np.linalg.norm(b_meas), s],
                               [b_ref / np.linalg.norm(b_ref), s_ref], [a_tam, a_sun])
            sigma = quat_to_mrp(dcm_to_quat(dcm))
            errors[case].append(math.degrees(attitude_error(sigma, truth["sigma_BN"][k])[0]))
            sun_errors[case].append(angle_deg(s, s_true))
    print(f"paper-attitude-model4, seed {args.seed}: {len(errors[cases[0]])} sunlit steps")
    width = max(map(len, cases))
    print(f"{'sun vector from':<{width}}  SVD mean  median  sun mean [deg]")
    for case in cases:
        e = np.array(errors[case])
        print(f"{case:<{width}}  {e.mean():8.2f}  {np.median(e):6.2f}  "
              f"{np.mean(sun_errors[case]):6.2f}")


if __name__ == "__main__":
    main()
