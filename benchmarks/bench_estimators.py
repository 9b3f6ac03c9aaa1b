"""Per-step cost of the estimator cores (targets of issue 5: filter <= 100 us, AR <= 30 us).

    python benchmarks/bench_estimators.py

Inputs are a realistic sunlit sample (24 photodiodes); medians of 5 repeats of 2000 steps.
"""

import numpy as np

from fmus.css_albedo.constellation import Constellation
from fmus.estimators.ar import AlbedoEstimatorCore
from fmus.estimators.attitude_filter import AttitudeFilterCore
from fmus.estimators.css_model import predicted_vector
from timing import per_step




def main():
    c = Constellation.default()
    s_N = np.array([0.6, 0.7, 0.38]) / np.linalg.norm([0.6, 0.7, 0.38])
    sigma = [0.1, 0.2, 0.3]
    from fmus.common.attitude import mrp_rotate
    y = (predicted_vector(c, np.array(mrp_rotate(sigma, s_N))) + 0.1).tolist()
    r = [7.1e6 * s_N[0], 7.1e6 * s_N[1], 7.1e6 * s_N[2]]
    rows = []
    for frame in ("inertial", "body"):
        ar = AlbedoEstimatorCore(c, frame=frame)
        rows.append((f"AR albedo estimator, {frame} frame",
                     per_step(lambda k: ar.step(y, sigma, s_N, 1.0, 1.496e11, r), 2000), 30))
    model = AlbedoEstimatorCore(c, mode="model")
    rows.append(("model-driven albedo KF",
                 per_step(lambda k: model.step(y, sigma, s_N, 1.0, 1.496e11, r,
                                               albedo_model_B=[0.1, 0.0, 0.0]), 2000), 30))
    for method in ("ekf", "svd_ekf", "svd"):
        for sensors in (("tam_css", "css") if method == "ekf" else ("tam_css",)):
            flt = AttitudeFilterCore(c, method=method, sensors=sensors, seed=1)
            flt.start(sigma, [0.05, -0.03, 0.02])
            rows.append((f"attitude filter {method} {sensors}", per_step(
                lambda k: flt.step(1.0, [0.05, -0.03, 0.02], y, [2e-5, 1e-5, -3e-5], s_N,
                                   [1e-5, 2e-5, 3e-5], 1.0, 1.496e11), 2000), 100))
    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  us/step  target")
    for name, us, target in rows:
        print(f"{name:<{width}}  {us:7.1f}  {target:5d}  {'ok' if us <= target else 'OVER'}")


if __name__ == "__main__":
    main()
