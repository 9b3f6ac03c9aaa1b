"""Per-step cost of the estimator cores. Targets: the photodiode path's EKF <= 100 us (24
photodiodes) and SVD <= 150 us, the AR estimator per photodiode <= 40 us; the summed-vector
path's filter <= 100 us, AR <= 30 us; the EKF with the albedo in its measurement model <= 1 ms;
the EKF calibrating every photodiode (calibrate = full: 102 states) <= 300 us.

    python benchmarks/bench_estimators.py

Inputs are a realistic sunlit sample (24 photodiodes), passed as the FMUs pass them (lists of
floats), with measurements close to the model (every filter update is taken, checked) and a still
spacecraft, so that the estimate stays where the measurements are. Each line: the best and the
median of 11 repeats of 2000 steps; the verdict is on the best (this machine is shared, and the
same code varies by 30 % from minute to minute).
"""

import numpy as np

from fmus.css_albedo.constellation import Constellation
from fmus.estimators.ar import AlbedoEstimatorCore, PhotodiodeAlbedoCore
from fmus.estimators.attitude_filter import AttitudeFilterCore
from fmus.estimators.css_model import direct_currents, predicted_vector
from fmus.common.attitude import mrp_rotate
from timing import per_step_spread as per_step


def main():
    c = Constellation.default()
    # inputs as the FMUs pass them: lists of Python floats
    s_N = (np.array([0.6, 0.7, 0.38]) / np.linalg.norm([0.6, 0.7, 0.38])).tolist()
    sigma = [0.1, 0.2, 0.3]
    omega = [0.05, -0.03, 0.02]
    y = (np.array(predicted_vector(c, mrp_rotate(sigma, s_N))) + 0.1).tolist()
    r = [7.1e6 * s_N[0], 7.1e6 * s_N[1], 7.1e6 * s_N[2]]
    rows = []
    for frame in ("inertial", "body"):
        # as in paper-attitude-ar: the filter's attitude, one step old, carried forward
        ar = AlbedoEstimatorCore(c, frame=frame, attitude_lag=1.0)
        rows.append((f"AR albedo estimator, {frame} frame",
                     per_step(lambda k: ar.step(y, sigma, s_N, 1.0, 1.496e11, r, omega), 2000),
                     30))
    s_B = mrp_rotate(sigma, s_N)
    currents = [v + 0.01 for v in direct_currents(c, s_B, 1.0)]
    pd = PhotodiodeAlbedoCore(c, attitude_lag=1.0)
    rows.append(("AR albedo estimator, per photodiode", per_step(
        lambda k: pd.step(currents, sigma, s_N, 1.0, 1.496e11, r, omega, (1e-6, 1e-6, 1e-6)),
        2000), 40))
    model = AlbedoEstimatorCore(c, mode="model")
    rows.append(("model-driven albedo KF",
                 per_step(lambda k: model.step(y, sigma, s_N, 1.0, 1.496e11, r,
                                               albedo_model_B=[0.1, 0.0, 0.0]), 2000), 30))
    # measurements consistent with the attitude (small errors), so that every update is taken
    B_N = [1e-5, 2e-5, 3e-5]
    B_meas = (np.array(mrp_rotate(sigma, B_N)) + 1e-7).tolist()
    y_meas = (np.array(predicted_vector(c, mrp_rotate(sigma, s_N))) + 0.01).tolist()
    w = [0.0, 0.0, 0.0]                   # a still spacecraft: the estimate stays at the truth
    I_meas = [v + 0.001 for v in direct_currents(c, s_B, 1.0)]
    I_alb = [0.0] * len(c)
    I_cal, I_none = list(I_meas), list(I_alb)
    for path, path_target in (("photodiodes", 150), ("vector", 100)):
        for method in ("ekf", "svd_ekf", "svd"):
            target = 100 if (path, method) == ("photodiodes", "ekf") else path_target
            for sensors in (("tam_css", "css") if method == "ekf" else ("tam_css",)):
                flt = AttitudeFilterCore(c, method=method, sensors=sensors, seed=1,
                                         init_error_deg=0.5, css_measurement=path)
                flt.start(sigma, w)
                rows.append((f"attitude filter {method} {sensors} {path}", per_step(
                    lambda k: flt.step(1.0, w, y_meas, B_meas, s_N, B_N, 1.0, 1.496e11,
                                       currents=I_meas, albedo_currents=I_alb), 2000), target))
                if flt.rejected or flt.css_rejected:
                    raise RuntimeError(f"{method} {sensors} {path}: {flt.rejected} updates "
                                       "refused: the benchmark would not time the update")
                if path == "photodiodes" and method == "ekf" and flt.css_used < 3:
                    raise RuntimeError(f"{sensors}: only {flt.css_used} photodiodes used")
    # the CSS-only EKF with the albedo in its model (onboard Table 1 lookup, 3 deg cells): the
    # spacecraft over the sunlit ground, 730 km up
    from fmus.estimators.onboard_albedo import OnboardAlbedo, onboard_map
    onboard = OnboardAlbedo(c, onboard_map("lookup", 3.0))
    r_low = [7.101e6 * v for v in s_N]
    I_alb, _ = onboard.currents(sigma, r_low, [1.496e11 * v for v in s_N], 0.0, jacobian=False)
    I_meas = [v + a for v, a in zip(direct_currents(c, s_B, 1.0), I_alb.tolist())]
    for method, sensors in (("ekf", "css"), ("ekf", "tam_css"), ("mekf", "css")):
        flt = AttitudeFilterCore(c, method=method, sensors=sensors, seed=1, init_error_deg=0.5,
                                 onboard=onboard)
        flt.start(sigma, w)
        rows.append((f"attitude filter {method} {sensors} albedo in model", per_step(
            lambda k: flt.step(1.0, w, y_meas, B_meas, s_N, B_N, 1.0, 1.496e11, currents=I_meas,
                               r_BN_N=r_low, gmst=0.0), 2000), 1000))
        if flt.css_used < 10:
            raise RuntimeError(f"albedo in model: only {flt.css_used} photodiodes used")
    # last: the calibrating filter sets the process's BLAS to one thread (fmus.estimators.blas)
    for sensors in ("tam_css",):
        flt = AttitudeFilterCore(c, method="ekf", sensors=sensors, seed=1, init_error_deg=0.5,
                                 calibrate="full")
        flt.start(sigma, w)
        rows.append((f"attitude filter ekf {sensors} calibrate full (102 states)", per_step(
            lambda k: flt.step(1.0, w, y_meas, B_meas, s_N, B_N, 1.0, 1.496e11, currents=I_cal,
                               albedo_currents=I_none), 1000), 300))
        if flt.css_used < 3:
            raise RuntimeError(f"calibrate full: only {flt.css_used} photodiodes used")
    width = max(len(r[0]) for r in rows)
    print(f"{'what':<{width}}  best us  median  target")
    for name, (best, median), target in rows:
        print(f"{name:<{width}}  {best:7.1f}  {median:6.1f}  {target:6d}  "
              f"{'ok' if best <= target else 'OVER'}")


if __name__ == "__main__":
    main()
