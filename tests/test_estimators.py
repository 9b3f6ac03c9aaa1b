"""The attitude filters part by part against independent derivations (finite differences, scipy),
then assembled and run as a whole with seeded noise and consistency checks (NEES)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fmus.common import attitude as att
from fmus.common.errors import ConfigError
from fmus.css_albedo.constellation import Constellation
from fmus.estimators import attitude_filter as af
from fmus.estimators import kalman, measurements as ms, propagation as pg, rotation as rot
from fmus.estimators.css_model import SunFromCss, predicted_vector, vector_and_jacobian
from fmus.estimators.parts import FilterState, NominalPhotodiodes
from fmus.estimators.single_frame import wahba_svd

C = Constellation.default()
rng = np.random.default_rng(21)
RATE = np.array([0.05, -0.03, 0.02])           # the paper scenario's initial body rate [rad/s]


def _fd(func, x, h=1e-7):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = h
        cols.append((np.asarray(func(x + d)) - np.asarray(func(x - d))) / (2 * h))
    return np.column_stack(cols)


# --- rotation algebra --------------------------------------------------------------------------
@pytest.mark.parametrize("i", range(4))
def test_mrp_composition_jacobians_against_finite_differences(i):
    gen = np.random.default_rng(40 + i)
    a, b = att.random_mrp(gen) * 0.95, att.random_mrp(gen) * 0.05
    c, Ja, Jb = rot.mrp_compose_jacobians(tuple(a), tuple(b))
    assert np.allclose(att.mrp_to_dcm(c), att.mrp_to_dcm(b) @ att.mrp_to_dcm(a), atol=1e-12)
    fa = _fd(lambda x: rot.mrp_compose_jacobians(tuple(x), tuple(b))[0], a)
    fb = _fd(lambda x: rot.mrp_compose_jacobians(tuple(a), tuple(x))[0], b)
    assert np.abs(np.array(Ja) - fa).max() < 1e-7 and np.abs(np.array(Jb) - fb).max() < 1e-7


@pytest.mark.parametrize("angle", [0.0, 2e-4, 0.06, 1.0, 3.0])
def test_mrp_of_rotation_vector_and_its_jacobian(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    phi = angle * axis
    m, J = rot.mrp_of_rotation_vector_jacobian(*phi)
    assert np.allclose(m, att.mrp_of_rotation_vector(*phi), atol=1e-15)
    numeric = _fd(lambda p: att.mrp_of_rotation_vector(*p), phi, 1e-6)
    assert np.abs(np.array(J) - numeric).max() < 1e-8, (J, numeric)


def test_right_jacobian_is_the_derivative_of_the_rotation_vector():
    """R(phi + d) = Exp(-J_r(phi) d)... : the DCM of phi + d against J_r's body-frame rotation."""
    phi = np.array([0.04, -0.05, 0.02])
    Jr = np.array(rot.so3_right_jacobian(*phi))
    d = np.array([1e-6, -2e-6, 0.5e-6])
    R = att.mrp_to_dcm(att.mrp_of_rotation_vector(*phi))
    R_d = att.mrp_to_dcm(att.mrp_of_rotation_vector(*(phi + d)))
    turned = rot.rotation_vector_between(att.dcm_to_mrp(R), att.dcm_to_mrp(R_d))
    assert np.allclose(turned, Jr @ d, atol=1e-12), (turned, Jr @ d)


def test_shadow_switch_keeps_the_attitude_and_maps_the_covariance():
    sigma = np.array([0.7, -0.6, 0.5])                    # |sigma| > 1
    P = np.diag([1e-4, 2e-4, 3e-4, 1e-6, 1e-6, 1e-6, 4e-6])
    P[0, 3] = P[3, 0] = 1e-6
    P[1, 6] = P[6, 1] = 2e-6
    s, Q = rot.shadow_switch(sigma, P)
    assert np.linalg.norm(s) < 1 and np.allclose(att.mrp_to_dcm(s), att.mrp_to_dcm(sigma))
    J = _fd(lambda v: -v / (v @ v), sigma)
    assert np.allclose(Q[:3, :3], J @ P[:3, :3] @ J.T, rtol=1e-6)
    assert np.allclose(Q[:3, 3:], J @ P[:3, 3:], rtol=1e-6) and np.allclose(Q[3:, 3:], P[3:, 3:])
    unchanged, same = rot.shadow_switch(np.array([0.1, 0.2, 0.3]), P)
    assert same is P


# --- propagation (fix 1: the exact transition matrix) ------------------------------------------
def _flow(propagator, sigma, bias, w0, w1, dt):
    """The propagator's own state flow in its error coordinates: (6,) -> (6,)."""
    s_ref = np.array(propagator.transition(tuple(sigma), tuple(bias), w0, w1, dt)[0])

    def flow(x):
        s0 = propagator.plus(sigma, x[:3]) if propagator.multiplicative else sigma + x[:3]
        s1 = np.array(propagator.transition(tuple(s0), tuple(bias + x[3:]), w0, w1, dt)[0])
        d = rot.rotation_vector_between(s_ref, s1) if propagator.multiplicative else s1
        return np.concatenate([d, bias + x[3:]])
    return flow


@pytest.mark.parametrize("method", ["ekf", "mekf"])
@pytest.mark.parametrize("i", range(4))
def test_transition_matrix_is_the_derivative_of_the_propagation_to_1e6(method, i):
    """Phi against central differences of the filter's own propagation over a 1-s step at the
    scenario's rates (0.06 rad/s), bias block included; the second-order matrix it replaced was
    off by 3e-4 .. 9e-4 (attitude) and 1.5-3 % (bias)."""
    gen = np.random.default_rng(60 + i)
    P = pg.PROPAGATORS[method]
    sigma, bias = att.random_mrp(gen) * 0.95, gen.standard_normal(3) * 1e-3
    w0 = tuple(RATE + gen.standard_normal(3) * 0.01)
    w1 = tuple(np.array(w0) + gen.standard_normal(3) * 1e-3)
    _, rows, _ = P.transition(tuple(sigma), tuple(bias), w0, w1, 1.0)
    Phi = np.eye(6)
    Phi[:3] = rows                                  # the bias rows are [0 I]
    numeric = _fd(_flow(P, sigma, bias, w0, w1, 1.0), np.zeros(6))
    assert np.abs(Phi - numeric).max() < 1e-6, np.abs(Phi - numeric).max()


@pytest.mark.parametrize("method", ["ekf", "mekf"])
@pytest.mark.parametrize("n", [6, 10, 102])
def test_covariance_propagation_is_phi_p_phi_t_plus_q(method, n):
    """propagate() updates only the attitude rows and columns (P[:3] <- M P, P[:, :3] <- P M^T
    with M the attitude rows of Phi, the columns as the rows' transpose): the same as the whole Phi P Phi^T + Q, Phi = [[M], [0 I]]
    (and the identity on the parts' states after the bias), to rounding."""
    gen = np.random.default_rng(80 + n)
    A = gen.standard_normal((n, n))
    P0 = A @ A.T * 1e-6 + np.eye(n) * 1e-8
    sigma, bias = np.array([0.2, -0.1, 0.4]), gen.standard_normal(3) * 1e-3
    w0, w1 = tuple(RATE), tuple(RATE + 1e-3)
    q_rates = np.full(n - 6, 1e-9) if n > 6 else None
    prop = pg.PROPAGATORS[method]
    _, rows, L = prop.transition(tuple(sigma), tuple(bias), w0, w1, 1.0)
    Phi = np.eye(n)
    Phi[:3, :6] = rows
    Q = np.zeros((n, n))
    L = np.array(L)
    Q[:3, :3] = (1e-4 ** 2 + 2e-8) * L @ L.T
    Q[3:6, 3:6] = np.eye(3) * 1e-7 ** 2
    if n > 6:
        Q[6:, 6:] = np.diag(q_rates)
    expected = Phi @ P0 @ Phi.T + Q
    given = P0.copy()
    _, P1 = pg.propagate(prop, sigma, bias, given, w0, w1, 1.0, 1e-4, 1e-7, q_rates,
                         hold_var=2e-8)
    assert np.abs(P1 - expected).max() <= 1e-14 * np.abs(expected).max(), \
        np.abs(P1 - expected).max()
    if n > kalman.LARGE:                        # symmetric to the last bit
        assert np.array_equal(P1, P1.T), np.abs(P1 - P1.T).max()
    if n == 6:                                   # a 6-state covariance is not changed in place
        assert np.array_equal(given, P0)


def test_propagation_of_the_mrp_matches_the_exact_constant_rate_rotation():
    sigma = np.array([0.2, -0.1, 0.4])
    s, _ = pg.propagate(pg.AdditiveMrp, sigma, np.zeros(3), np.eye(6) * 1e-6, tuple(RATE),
                        tuple(RATE), 1.0, 0.0, 0.0)
    assert np.allclose(s, att.mrp_advance(sigma, RATE, 1.0), atol=1e-12)


def test_propagation_across_the_shadow_set_boundary_maps_the_covariance():
    """A step that carries |sigma| over 1 returns the shadow set and P = F P0 F^T with F the
    finite-difference Jacobian of the switched flow."""
    sigma = np.array([0.0, 0.0, 0.99])                # 178 deg about z
    omega = (0.01, -0.02, 0.06)                       # turning further about z: |sigma| passes 1

    def flow(s0):
        return pg.propagate(pg.AdditiveMrp, s0, np.zeros(3), np.eye(6), omega, omega, 1.0,
                            0.0, 0.0)[0]
    s1 = flow(sigma)
    assert np.linalg.norm(s1) < 1.0 and s1[2] < 0, s1            # the shadow set
    numeric = _fd(flow, sigma, 1e-6)
    _, P1 = pg.propagate(pg.AdditiveMrp, sigma, np.zeros(3), np.diag([1.0] * 3 + [0.0] * 3),
                         omega, omega, 1.0, 0.0, 0.0)
    assert np.allclose(P1[:3, :3], numeric @ numeric.T, rtol=1e-5, atol=1e-8)


def test_process_noise_of_a_held_gyro_sample_grows_with_the_hold():
    assert pg.hold_variance(6e-4, 0.0, 1.0) == pytest.approx((6e-4 * 0.5) ** 2)
    assert pg.hold_variance(6e-4, 3.0, 1.0) == pytest.approx((6e-4 * 3.5) ** 2)
    P0 = np.eye(6) * 1e-8
    _, quiet = pg.propagate(pg.AdditiveMrp, np.zeros(3), np.zeros(3), P0, tuple(RATE),
                            tuple(RATE), 1.0, 1e-4, 0.0)
    _, held = pg.propagate(pg.AdditiveMrp, np.zeros(3), np.zeros(3), P0, tuple(RATE),
                           tuple(RATE), 1.0, 1e-4, 0.0, hold_var=pg.hold_variance(6e-4, 3.0, 1.0))
    # the MRP of a small angle is a quarter of it
    assert np.allclose(np.diag(held - quiet)[:3], (6e-4 * 3.5 / 4) ** 2, rtol=1e-3)


# --- Kalman update, gates, repair ---------------------------------------------------------------
def test_kalman_update_is_the_textbook_update():
    gen = np.random.default_rng(3)
    A = gen.standard_normal((6, 6))
    P = A @ A.T + np.eye(6)
    H = gen.standard_normal((4, 6))
    R = np.diag([0.5, 1.0, 2.0, 0.3])
    e = gen.standard_normal(4)
    dx, P1, ok, d2 = kalman.kalman_update(None, P, e, H, R)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    assert ok and np.allclose(dx, K @ e) and np.allclose(P1, (np.eye(6) - K @ H) @ P)
    assert d2 == pytest.approx(e @ np.linalg.solve(S, e))
    same, P2, refused, _ = kalman.kalman_update(np.zeros(6), P, e, H, R, gate=0.1 * d2)
    assert not refused and np.all(same == 0.0) and P2 is P


def test_update_with_calibration_rows_is_the_dense_update_and_stays_symmetric():
    """solve_update (P - Y^T Y by the Cholesky factor of S, issue 23's speed) against the dense
    formula P - P H^T S^-1 H P, for the calibrating filter's shapes: 102 states, photodiode rows
    on the attitude and their own 4 calibration columns, 3 magnetometer rows; a symmetric P
    stays symmetric to the last bit."""
    gen = np.random.default_rng(23)
    n, k = 102, 24
    A = gen.standard_normal((n, n))
    P = A @ A.T * 1e-6 + np.eye(n) * 1e-8
    lit = gen.choice(k, 20, replace=False)
    H = np.zeros((23, n))
    H[:, :3] = gen.standard_normal((23, 3))
    for r, i in enumerate(lit):
        H[r, 6 + i + k * np.arange(4)] = gen.standard_normal(4)
    R = np.full(23, 4e-4)
    e = gen.standard_normal(23) * 0.02
    HP = H @ P
    S = HP @ H.T + np.diag(R)
    dx, P1, ok, d2 = kalman.solve_update(P, HP, S, e)
    K = P @ H.T @ np.linalg.inv(S)
    want = P - K @ S @ K.T
    worst = np.abs(P1 - want).max() / np.abs(want).max()
    assert ok and worst <= 1e-12, f"P: largest difference {worst:.3g} of its largest entry, " \
        "tolerance 1e-12"
    dx_error = np.abs(dx - K @ e).max() / np.abs(K @ e).max()
    assert dx_error <= 1e-12, f"dx: {dx_error:.3g} of its largest entry, tolerance 1e-12"
    assert d2 == pytest.approx(e @ np.linalg.solve(S, e), rel=1e-12), d2
    assert np.array_equal(P1, P1.T), np.abs(P1 - P1.T).max()


def test_turning_the_attitude_rows_is_t_p_t_transposed_and_symmetric():
    """turn_attitude_rows (the propagation's and the shadow switch's covariance map) against the
    dense T P T^T, T the identity with its attitude rows [M 0]."""
    gen = np.random.default_rng(24)
    for n, w in ((6, 6), (102, 6), (102, 3), (7, 3), (13, 3)):
        A = gen.standard_normal((n, n))
        P = A @ A.T * 1e-6
        M = np.eye(3, w) + 0.05 * gen.standard_normal((3, w))
        T = np.eye(n)
        T[:3, :w] = M
        want = T @ P @ T.T
        got = rot.turn_attitude_rows(P.copy(), M)
        worst = np.abs(got - want).max() / np.abs(want).max()
        assert worst <= 1e-14, f"n={n}, w={w}: largest difference {worst:.3g} of the largest " \
            "entry, tolerance 1e-14"
        if n > kalman.LARGE:                    # (a small one is symmetrised at its update)
            assert np.array_equal(got, got.T), (n, w, np.abs(got - got.T).max())


def test_gates_refuse_what_is_beyond_them():
    P = np.eye(3) * 1e-4
    H = np.eye(3)
    R = np.full(3, 1e-4)
    e = np.array([0.001, 0.1, -0.002])
    assert kalman.scalar_gate(H, P, e, R, 25.0).tolist() == [True, False, True]
    assert not kalman.block_gate(H, P, e, np.diag(R), 25.0)
    assert kalman.block_gate(H, P, e * 0.01, np.diag(R), 25.0)


def test_covariance_repair_is_reported():
    fixed, repaired = kalman.repair_covariance(np.diag([1e-4, 1e-4, -1e-6, 1e-6, 1e-6, 1e-6]))
    assert repaired and np.all(np.linalg.eigvalsh(fixed) > 0)
    assert not kalman.repair_covariance(np.eye(6))[1]
    flt = af.AttitudeFilterCore(C, seed=1)
    flt.start([0.1, 0.2, 0.3], [0.05, -0.03, 0.02])
    flt.P[2, 2] = -1.0                                     # poisoned from outside
    out = flt.step(1.0, [0.05, -0.03, 0.02], [1.0, 0.5, 0.2], [2e-5, 1e-5, -3e-5],
                   [0.6, 0.7, 0.38], [1e-5, 2e-5, 3e-5], 1.0, 1.496e11)
    assert out["repairs"][0] >= 1 and np.all(np.linalg.eigvalsh(flt.P) > 0)


# --- single frame ------------------------------------------------------------------------------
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
        C_svd, P = wahba_svd(body, refs, 1.0 / sd ** 2)
        if trial == 0:
            rotation, _ = Rotation.align_vectors(body, refs, weights=1.0 / sd ** 2)
            assert np.abs(rotation.as_matrix() - C_svd).max() < 1e-12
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


def test_css_vector_model_jacobian_against_finite_differences_away_from_fov_edges():
    s = np.array([0.3, -0.5, 0.8])
    s /= np.linalg.norm(s)
    y, M = vector_and_jacobian(C, s, 0.97)
    assert np.allclose(y, predicted_vector(C, s, 0.97))
    assert np.allclose(M, _fd(lambda v: predicted_vector(C, v, 0.97), s, 1e-6), atol=1e-6)


# --- measurement models: the analytic rows against their finite-difference fallback ------------
def _sample(gen):
    """A state and a sample with no photodiode near its field-of-view edge."""
    while True:
        state = FilterState(6)
        state.sigma = att.random_mrp(gen) * 0.9
        state.P = np.eye(6) * 1e-8
        s_N = gen.standard_normal(3)
        s_N /= np.linalg.norm(s_N)
        c = C.normals_B @ (att.mrp_to_dcm(state.sigma) @ s_N)
        if np.min(np.abs(c - np.maximum(C.cos_fov, 0.0))) > 1e-3:
            break
    sample = ms.Sample()
    sample.s_N, sample.factor = tuple(s_N), 0.93
    sample.B_ref = tuple(gen.standard_normal(3) * 2e-5)
    sample.B_meas = tuple(att.mrp_to_dcm(state.sigma) @ np.array(sample.B_ref) + 1e-7)
    sample.vector = tuple(np.array(predicted_vector(C, att.mrp_to_dcm(state.sigma) @ s_N,
                                                    0.93)) + 0.01)
    sample.currents = np.maximum(C.direct(att.mrp_to_dcm(state.sigma) @ s_N, 0.93) + 0.01, 0.0)
    sample.removed = np.full(len(C), 0.002)
    return state, sample


@pytest.mark.parametrize("model", ["tam", "vector", "photodiodes"])
@pytest.mark.parametrize("i", range(3))
def test_measurement_rows_match_their_finite_difference_jacobian(model, i):
    state, sample = _sample(np.random.default_rng(100 + i))
    m = {"tam": lambda: ms.Magnetometer(6, 300e-9),
         "vector": lambda: ms.CssVector(6, C, np.eye(3) * 1e-3),
         "photodiodes": lambda: ms.Photodiodes(6, C, NominalPhotodiodes(C), 0.02, 1.0, 16.2)}[model]()
    e, H, R, idx = m.rows(state, sample)
    e_fd, H_fd, R_fd, idx_fd = ms.MeasurementModel.rows(m, state, sample)
    assert np.array_equal(idx, idx_fd) and np.allclose(e, e_fd, atol=1e-13)
    w = H.shape[1]                         # rows on the attitude only: the rest are zeros
    assert np.abs(H - H_fd[:, :w]).max() < 1e-6 * max(1.0, np.abs(H).max()), (H, H_fd)
    assert np.abs(H_fd[:, w:]).max() < 1e-9
    assert np.allclose(R, R_fd)
    if model == "photodiodes":
        assert idx.size >= 3
        # R = noise^2 + (1 + rho) / (1 - rho) (albedo_rel_std a)^2, rho = exp(-1 s / 16.2 s)
        rho = math.exp(-1.0 / 16.2)
        m.set_step(1.0)
        assert m.rows(state, sample)[2] == pytest.approx(
            4e-4 + (1 + rho) / (1 - rho) * 0.002 ** 2)


def test_white_equivalent_of_a_correlated_error():
    assert ms.white_equivalent(0.0, 1.0) == 1.0
    assert ms.white_equivalent(16.2, 1.0) == pytest.approx((1 + 0.9401) / (1 - 0.9401), rel=1e-3)
    # half the step: twice the samples of the same error, each weighs half
    assert ms.white_equivalent(16.2, 0.5) == pytest.approx(2 * ms.white_equivalent(16.2, 1.0),
                                                           rel=2e-3)


# --- assembly: what cannot work is refused at set-up ---------------------------------------------
@pytest.mark.parametrize("kwargs, words", [
    (dict(method="ukf"), "method='ukf': choose one of auto, ekf, mekf, svd, svd_ekf"),
    (dict(sensors="star"), "sensors='star': choose one of tam_css, css, tam"),
    (dict(method="svd", sensors="css"), "needs two vector sensors"),
    (dict(tam_noise_std=-1.0), "tam_noise_std"),
    (dict(css_noise_std=0.0), "css_noise_std=0 with sensors='tam_css'"),
    (dict(tam_noise_std=0.0, sensors="tam"), "tam_noise_std=0 with sensors='tam'"),
])
def test_bad_filter_settings_are_refused_naming_the_parameters(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        af.AttitudeFilterCore(C, **kwargs)


def test_the_css_noise_may_be_zero_when_no_css_is_used():
    af.AttitudeFilterCore(C, sensors="tam", css_noise_std=0.0)


# --- the whole filter --------------------------------------------------------------------------
def _simulate_filter(seed, steps=400, method="ekf", sensors="tam_css", dropout=(), dt=1.0):
    """Truth, gyro, TAM and CSS photodiodes without albedo; the filter told the true noise (no
    model error). ``dropout``: the steps whose gyro sample is NaN. Returns (nees (n,), errors
    [deg] (n,), the filter)."""
    from fmus.orbit_env import AttitudeTruthCore, OrbitEnvironmentCore
    from fmus.css_albedo.core import CssAlbedoCore

    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    truth = AttitudeTruthCore(seed=seed, random_attitude_0=True)
    css = CssAlbedoCore(C, None, noise_std=0.02, seed=seed + 1000)
    flt = af.AttitudeFilterCore(C, method=method, sensors=sensors, gate=0.0, seed=seed + 2000)
    e = env.evaluate(0.0)
    tv = truth.sample(e["B_N"])
    flt.start(tv["sigma_BN"], tv["omega_meas_B"])
    nees, errors = [], []
    for k in range(1, steps + 1):
        e = env.evaluate(k * dt)
        tv = dict(truth.step(dt, e["B_N"]))
        cv = css.evaluate(e["r_BN_N"], e["r_SN_N"], tv["sigma_BN"], e["shadow"][0], e["gmst"][0])
        gyro = [math.nan] * 3 if k in dropout else tv["omega_meas_B"]
        out = flt.step(dt, gyro, cv["y_css_B"], tv["B_meas_B"], e["sHat_N"], e["B_N"],
                       e["shadow"][0], e["sun_distance"][0], currents=cv["I"],
                       albedo_currents=[0.0] * len(C))
        est = np.array(out["sigma_BN_est"])
        true = np.array(tv["sigma_BN"])
        if np.linalg.norm(est - true) > np.linalg.norm(est - att.mrp_shadow(true)):
            true = att.mrp_shadow(true)
        d = est - true
        nees.append(float(d @ np.linalg.solve(flt.mrp_covariance(), d)))
        errors.append(math.degrees(af.attitude_error(est, tv["sigma_BN"])[0]))
    return np.array(nees), np.array(errors), flt


@pytest.mark.parametrize("method", ["ekf", "mekf"])
def test_tam_css_filter_is_consistent_nees_within_its_95_percent_bounds(method):
    """Gyro, magnetometer and the photodiodes (the CSS used: photodiodes in every sunlit update,
    none skipped): the NEES averaged over 12 runs inside chi-square(36)/12's 95 % bounds, and
    per step inside them on most steps."""
    from scipy.stats import chi2
    runs = [_simulate_filter(seed, method=method) for seed in range(12)]
    for _, _, flt in runs:
        assert flt.css_skipped == 0 and flt.skipped == 0, (flt.css_skipped, flt.skipped)
    late = np.array([r[0] for r in runs])[:, 100:].mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 36) / 12
    inside = np.mean((late > lo) & (late < hi))
    assert lo < late.mean() < hi, (late.mean(), lo, hi)
    assert inside > 0.8, inside


def test_the_photodiodes_are_used_in_the_tam_css_filter():
    """The update counts the photodiodes it used: every sunlit step uses some."""
    from fmus.orbit_env import OrbitEnvironmentCore
    _, errors, flt = _simulate_filter(4, steps=50)
    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    assert env.evaluate(50.0)["shadow"][0] == 1.0
    assert flt.css_used > 0 and flt.css_skipped == 0, (flt.css_used, flt.css_skipped)


@pytest.mark.parametrize("method", ["ekf", "mekf"])
def test_filter_converges_from_five_degrees(method):
    _, errors, _ = _simulate_filter(3, steps=300, method=method)
    assert errors[-100:].mean() < 0.3 and errors[0] < 6.0, (errors[0], errors[-100:].mean())


def test_a_gyro_dropout_keeps_its_time():
    """Two NaN gyro samples: each step is propagated with the last rate held (the time is not
    lost), the samples are counted, and 5 s later the error is back near the run without them
    (before: the lost seconds took the estimate from 0.48 to 3.64 deg on the tumbling truth)."""
    _, base, _ = _simulate_filter(5, steps=120)
    _, cut, flt = _simulate_filter(5, steps=120, dropout=(30, 31))
    assert flt.skipped == 2
    assert cut[31] < base[31] + 0.2 and cut[36] < base[36] + 0.1, (cut[28:38], base[28:38])
    assert cut[40:].mean() < 1.1 * base[40:].mean() + 0.01, (cut[40:].mean(), base[40:].mean())
