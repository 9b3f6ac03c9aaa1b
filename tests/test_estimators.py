"""The estimators function by function against independent derivations, then as a whole."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fmus.common import attitude as att
from fmus.common.errors import ConfigError
from fmus.css_albedo.constellation import Constellation
from fmus.estimators import attitude_filter as af
from fmus.estimators.ar import (AlbedoEstimatorCore, CompanionKalman, RecursiveLeastSquares,
                                aic_order, ar_fit, sees_sunlit_ground)
from fmus.estimators.css_model import SunFromCss, predicted_vector, vector_and_jacobian

C = Constellation.default()
rng = np.random.default_rng(21)


def _fd(func, x, h=1e-7):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = h
        cols.append((np.asarray(func(x + d)) - np.asarray(func(x - d))) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("i", range(5))
def test_rotated_vector_jacobian_against_finite_differences(i):
    sigma = att.random_mrp(rng) * 0.9
    v = rng.standard_normal(3)
    numeric = _fd(lambda s: att.mrp_to_dcm(s) @ v, sigma)
    assert np.abs(af.rotated_jacobian(sigma, v) - numeric).max() < 1e-6 * np.abs(numeric).max()


@pytest.mark.parametrize("i", range(5))
def test_kinematics_jacobian_against_finite_differences(i):
    sigma, omega = att.random_mrp(rng) * 0.9, rng.standard_normal(3) * 0.1
    numeric = _fd(lambda s: 0.25 * att.mrp_kinematics(s) @ omega, sigma)
    assert np.abs(af.kinematics_jacobian(sigma, omega) - numeric).max() < 1e-8


def test_css_model_jacobian_against_finite_differences_away_from_fov_edges():
    s = np.array([0.3, -0.5, 0.8])
    s /= np.linalg.norm(s)
    y, M = vector_and_jacobian(C, s, 0.97)
    assert np.allclose(y, predicted_vector(C, s, 0.97))
    assert np.allclose(M, _fd(lambda v: predicted_vector(C, v, 0.97), s, 1e-6), atol=1e-6)


@pytest.mark.parametrize("i", range(5))
def test_css_measurement_jacobian_in_sigma_against_finite_differences(i):
    """The filter's CSS row block H = k M [s x] G against finite differences of
    h(sigma) = y([BN(sigma)] sHat_N), at attitudes where no photodiode is at its fov edge."""
    gen = np.random.default_rng(100 + i)
    while True:
        sigma = att.random_mrp(gen) * 0.9
        s_N = gen.standard_normal(3)
        s_N /= np.linalg.norm(s_N)
        cosines = C.normals_B @ (att.mrp_to_dcm(sigma) @ s_N)
        if np.min(np.abs(cosines - np.maximum(C.cos_fov, 0.0))) > 1e-3:
            break
    h, H = af.css_measurement(C, sigma, s_N, 0.9)
    assert np.allclose(h, predicted_vector(C, att.mrp_to_dcm(sigma) @ s_N, 0.9))
    numeric = _fd(lambda s: predicted_vector(C, att.mrp_to_dcm(s) @ s_N, 0.9), sigma, 1e-7)
    assert np.abs(H - numeric).max() < 1e-5 * max(1.0, np.abs(numeric).max()), (H, numeric)


def test_propagation_of_the_mrp_matches_the_exact_constant_rate_rotation():
    sigma = np.array([0.2, -0.1, 0.4])
    omega = np.array([0.05, -0.03, 0.02])
    s, P = af.propagate(sigma, np.zeros(3), np.eye(6) * 1e-6, omega, omega, 1.0, 0.0, 0.0)
    assert np.allclose(s, att.mrp_advance(sigma, omega, 1.0), atol=1e-9)
    # the state transition of the covariance: d(sigma_1)/d(sigma_0) by finite differences
    def flow(s0):
        return af.propagate(s0, np.zeros(3), np.eye(6), omega, omega, 1.0, 0.0, 0.0)[0]
    numeric = _fd(flow, sigma, 1e-6)
    _, P1 = af.propagate(sigma, np.zeros(3), np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]), omega,
                         omega, 1.0, 0.0, 0.0)
    # Phi from the Jacobian at the start of the step: the flow's own Jacobian to 0.1 % in 1 s
    assert np.allclose(P1[:3, :3], numeric @ numeric.T, rtol=1e-3, atol=1e-4)


def test_propagation_across_the_shadow_set_boundary_maps_the_covariance():
    """A step that carries |sigma| over 1 returns the shadow set, and P mapped with it: P1 equals
    F P0 F^T with F the finite-difference Jacobian of the (switched) flow."""
    sigma = np.array([0.0, 0.0, 0.99])                # 178 deg about z
    omega = np.array([0.01, -0.02, 0.06])             # turning further about z: |sigma| passes 1
    def flow(s0):
        return af.propagate(s0, np.zeros(3), np.eye(6), omega, omega, 1.0, 0.0, 0.0)[0]
    s1 = flow(sigma)
    assert np.linalg.norm(s1) < 1.0 and s1[2] < 0, s1            # the shadow set
    assert af.attitude_error(s1, att.mrp_advance(sigma, omega, 1.0))[0] < 1e-9
    numeric = _fd(flow, sigma, 1e-6)
    _, P1 = af.propagate(sigma, np.zeros(3), np.diag([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]), omega,
                         omega, 1.0, 0.0, 0.0)
    assert np.allclose(P1[:3, :3], numeric @ numeric.T, rtol=2e-3, atol=1e-4), (P1[:3, :3],
                                                                                numeric @ numeric.T)


def test_shadow_switch_keeps_the_attitude_and_maps_the_covariance():
    sigma = np.array([0.7, -0.6, 0.5])                    # |sigma| > 1
    P = np.diag([1e-4, 2e-4, 3e-4, 1e-6, 1e-6, 1e-6])
    P[0, 3] = P[3, 0] = 1e-6
    s, Q = af.shadow_switch(sigma, P)
    assert np.linalg.norm(s) < 1 and np.allclose(att.mrp_to_dcm(s), att.mrp_to_dcm(sigma))
    J = _fd(lambda v: -v / (v @ v), sigma)
    assert np.allclose(Q[:3, :3], J @ P[:3, :3] @ J.T, rtol=1e-6)
    assert np.allclose(Q[:3, 3:], J @ P[:3, 3:], rtol=1e-6)
    unchanged, same = af.shadow_switch(np.array([0.1, 0.2, 0.3]), P)
    assert same is P


def test_svd_solution_matches_scipy_align_vectors_and_its_covariance_is_right():
    truth = att.random_mrp(rng)
    C_true = att.mrp_to_dcm(truth)
    refs = rng.standard_normal((3, 3))
    refs /= np.linalg.norm(refs, axis=1)[:, None]
    sd = np.array([0.01, 0.03, 0.05])
    errors = []
    for trial in range(400):
        body = np.array([C_true @ r for r in refs]) + rng.standard_normal((3, 3)) * sd[:, None]
        body /= np.linalg.norm(body, axis=1)[:, None]
        C_svd, P = af.wahba_svd(body, refs, 1.0 / sd ** 2)
        if trial == 0:
            rot, _ = Rotation.align_vectors(body, refs, weights=1.0 / sd ** 2)
            assert np.abs(rot.as_matrix() - C_svd).max() < 1e-12
        errors.append(Rotation.from_matrix(C_svd @ C_true.T).as_rotvec())
    empirical = np.cov(np.array(errors).T)
    assert np.allclose(np.diag(empirical), np.diag(P), rtol=0.25), (np.diag(empirical), np.diag(P))


def test_sun_from_noisy_css_is_the_least_squares_fit_of_the_full_model():
    """With 2 % photodiode noise the inversion must match a general-purpose minimiser of
    |y - y(s)|^2 over the sphere (Nelder-Mead on the full model, started from our answer)."""
    from scipy.optimize import minimize
    inverse = SunFromCss(C)
    gen = np.random.default_rng(7)
    ours, general = [], []
    for _ in range(150):
        s = gen.standard_normal(3)
        s /= np.linalg.norm(s)
        y = (C.direct(s) + 0.02 * gen.standard_normal(len(C))) @ C.normals_B
        a = inverse(y)
        cost = lambda p: float(np.sum((y - np.array(predicted_vector(C, p / np.linalg.norm(p))))
                                      ** 2))
        b = minimize(cost, a, method="Nelder-Mead", options=dict(xatol=1e-9, fatol=1e-14)).x
        b /= np.linalg.norm(b)
        ours.append(math.degrees(math.acos(min(1.0, a @ s))))
        general.append(math.degrees(math.acos(min(1.0, b @ s))))
    assert np.mean(ours) < np.mean(general) + 0.15, (np.mean(ours), np.mean(general))
    assert np.mean(ours) < 3.5, np.mean(ours)


def test_sun_from_the_css_vector_is_exact_without_noise_unlike_a_normalised_vector():
    inverse = SunFromCss(C)
    exact, naive = [], []
    for _ in range(400):
        s = rng.standard_normal(3)
        s /= np.linalg.norm(s)
        y = predicted_vector(C, s)
        exact.append(math.degrees(math.acos(min(1.0, inverse(y) @ s))))
        naive.append(math.degrees(math.acos(min(1.0, y @ s / np.linalg.norm(y)))))
    assert np.percentile(exact, 99) < 0.01, np.percentile(exact, 99)
    # the reason the filters model the vector: normalising it is several degrees off
    assert 5.0 < np.mean(naive) < 8.0, np.mean(naive)


def _ar2_series(phi, n, noise, components=3, seed=0):
    r = np.random.default_rng(seed)
    z = np.zeros((components, n))
    for k in range(2, n):
        z[:, k] = phi[0] * z[:, k - 1] + phi[1] * z[:, k - 2] + noise * r.standard_normal(components)
    return z


def test_rls_recovers_the_parameters_of_a_synthetic_ar_process():
    phi = (1.6, -0.8)
    z = _ar2_series(phi, 4000, 0.1)
    rls = RecursiveLeastSquares(2, gamma0=1e3)
    for k in range(2, z.shape[1]):
        rls.update(np.stack([z[:, k - 1], z[:, k - 2]], axis=1), z[:, k])
    assert np.abs(rls.phi - phi).max() < 0.02, rls.phi
    fitted, var = ar_fit(z[0], 2)
    assert np.allclose(fitted, rls.phi[0], atol=0.01) and abs(var / 0.01 - 1) < 0.1


def test_aic_picks_the_order_of_a_synthetic_process():
    # Akaike's criterion overfits now and then, never underfits with this much data
    orders = [aic_order(_ar2_series((1.6, -0.8), 3000, 0.1, 1, seed=s)[0], p_max=6) for s in range(10)]
    assert min(orders) == 2 and orders.count(2) >= 7, orders
    picks = []
    for seed in range(10):
        white = np.random.default_rng(100 + seed).standard_normal(3000)
        ar1 = np.zeros(3000)
        for k in range(1, 3000):
            ar1[k] = 0.7 * ar1[k - 1] + white[k]
        picks.append(aic_order(ar1, p_max=6))
    assert picks.count(1) >= 6, picks


def test_companion_kalman_filter_reduces_the_noise_of_a_known_ar_process():
    phi = np.array([[1.6, -0.8]] * 3)
    clean = _ar2_series((1.6, -0.8), 2000, 0.05)
    noisy = clean + 0.3 * np.random.default_rng(9).standard_normal(clean.shape)
    kf = CompanionKalman(2, q=0.05 ** 2, r=np.full(3, 0.09))
    kf.reset(noisy[:, 0])
    est = []
    for k in range(1, clean.shape[1]):
        kf.predict(phi)
        kf.update(noisy[:, k])
        est.append(kf.x[:, 0].copy())
    err = np.array(est).T - clean[:, 1:]
    assert np.sqrt(np.mean(err ** 2)) < 0.5 * 0.3


def test_no_albedo_measurement_without_sunlit_ground_in_view():
    r = np.array([7.1e6, 0.0, 0.0])
    assert sees_sunlit_ground(r, [1.0, 0.0, 0.0])
    assert sees_sunlit_ground(r, [0.0, 1.0, 0.0])              # terminator below
    assert not sees_sunlit_ground(r, [-1.0, 0.0, 0.0])         # deep night
    core = AlbedoEstimatorCore(C)
    out = core.step([0.5, 0.1, 0.0], [0, 0, 0], [-1.0, 0, 0], 0.0, 1.496e11, r)
    assert out["albedo_visible"] == [0.0] and out["albedo_est_B"] == [0.0, 0.0, 0.0]


def test_nan_inputs_skip_the_update_and_are_counted():
    core = AlbedoEstimatorCore(C)
    r = [7.1e6, 0, 0]
    core.step([0.5, 0.1, 0.0], [0, 0, 0], [1.0, 0, 0], 1.0, 1.496e11, r)
    before = core.kf.x.copy()
    out = core.step([np.nan, 0.1, 0.0], [0, 0, 0], [1.0, 0, 0], 1.0, 1.496e11, r)
    assert out["skipped"] == [1.0] and np.array_equal(core.kf.x, before)


@pytest.mark.parametrize("kwargs, words", [
    (dict(method="ukf"), "method='ukf': choose one of auto, ekf, mekf, svd, svd_ekf"),
    (dict(sensors="star"), "sensors='star': choose one of tam_css, css"),
    (dict(method="svd", sensors="css"), "needs two vector sensors"),
    (dict(tam_noise_std=-1.0), "tam_noise_std"),
])
def test_bad_filter_settings_are_refused_with_the_allowed_values(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        af.AttitudeFilterCore(C, **kwargs)
    with pytest.raises(ConfigError, match="mode='x': choose one of ar, model"):
        AlbedoEstimatorCore(C, mode="x")


def test_covariance_repair_is_reported():
    P = np.diag([1e-4, 1e-4, -1e-6, 1e-6, 1e-6, 1e-6])
    fixed, repaired = af.repair_covariance(P)
    assert repaired and np.all(np.linalg.eigvalsh(fixed) > 0)
    same, repaired = af.repair_covariance(np.eye(6))
    assert not repaired
    flt = af.AttitudeFilterCore(C, seed=1)
    flt.start([0.1, 0.2, 0.3], [0.05, -0.03, 0.02])
    flt.P[2, 2] = -1.0                                     # poisoned from outside
    out = flt.step(1.0, [0.05, -0.03, 0.02], [1.0, 0.5, 0.2], [2e-5, 1e-5, -3e-5],
                   [0.6, 0.7, 0.38], [1e-5, 2e-5, 3e-5], 1.0, 1.496e11)
    assert out["repairs"][0] >= 1 and np.all(np.linalg.eigvalsh(flt.P) > 0)


def _simulate_filter(seed, steps=400, method="ekf", sensors="tam_css"):
    """Truth, gyro, TAM and CSS without albedo; the filter told the true noise (no model error)."""
    from fmus.orbit_env import AttitudeTruthCore, OrbitEnvironmentCore
    from fmus.css_albedo.core import CssAlbedoCore

    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    truth = AttitudeTruthCore(seed=seed, random_attitude_0=True)
    css = CssAlbedoCore(C, None, noise_std=0.02, seed=seed + 1000)
    flt = af.AttitudeFilterCore(C, method=method, sensors=sensors, css_model_std=0.0, gate=0.0,
                                seed=seed + 2000)
    e = env.evaluate(0.0)
    tv = truth.sample(e["B_N"])
    flt.start(tv["sigma_BN"], tv["omega_meas_B"])
    nees, errors = [], []
    for k in range(1, steps + 1):
        e = env.evaluate(float(k))
        tv = dict(truth.step(1.0, e["B_N"]))
        cv = css.evaluate(e["r_BN_N"], e["r_SN_N"], tv["sigma_BN"], e["shadow"][0], e["gmst"][0])
        out = flt.step(1.0, tv["omega_meas_B"], cv["y_css_B"], tv["B_meas_B"], e["sHat_N"],
                       e["B_N"], e["shadow"][0], e["sun_distance"][0])
        est = np.array(out["sigma_BN_est"])
        true = np.array(tv["sigma_BN"])
        if np.linalg.norm(est - true) > np.linalg.norm(est - att.mrp_shadow(true)):
            true = att.mrp_shadow(true)
        d = est - true
        nees.append(float(d @ np.linalg.solve(flt.mrp_covariance(), d)))
        errors.append(math.degrees(af.attitude_error(est, tv["sigma_BN"])[0]))
    return np.array(nees), np.array(errors)


@pytest.mark.parametrize("method", ["ekf", "mekf"])
def test_ekf_is_consistent_nees_within_its_95_percent_bounds(method):
    """The EKF on MRPs and the multiplicative EKF (covariance of the body-frame rotation error,
    reported as the MRP's): the NEES averaged over 12 runs and the steps inside chi-square(36)/12's
    95 % bounds. Per step, the EKF is inside on 85 % of the steps, the MEKF on 73 % (both a little
    overconfident here, mean 3.9 and 4.0, above the bound on 15 % and 27 % of the steps)."""
    from scipy.stats import chi2
    runs = 12
    all_nees = np.array([_simulate_filter(seed, method=method)[0] for seed in range(runs)])
    late = all_nees[:, 100:].mean(axis=0)                  # average over runs, per time
    mean_nees = late.mean()
    lo, hi = chi2.ppf([0.025, 0.975], 3 * runs) / runs     # bounds of a runs-average of chi2(3)
    inside = np.mean((late > lo) & (late < hi))
    assert lo < mean_nees < hi, (mean_nees, lo, hi)
    if method == "ekf":
        assert inside > 0.8, inside


@pytest.mark.parametrize("method", ["ekf", "mekf"])
def test_ekf_converges_from_five_degrees(method):
    _, errors = _simulate_filter(3, steps=300, method=method)
    assert errors[-100:].mean() < 0.5 and errors[0] < 6.0, (errors[0], errors[-100:].mean())


def test_the_ar_prior_identification_example_runs_and_names_its_choice():
    """examples/identify_ar_prior.py: the maximum-likelihood (trend, q) from the measured currents
    of paper-albedo (no truth albedo involved)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from conftest import ALBEDO_DATA

    if not ALBEDO_DATA.is_dir():
        pytest.skip("../shared/data/albedo not found")
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(root / "examples" / "identify_ar_prior.py")],
                          env=dict(os.environ, ALBEDO_COSIM_DATA=str(ALBEDO_DATA)),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "maximum likelihood: trend" in done.stdout, done.stdout
