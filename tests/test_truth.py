"""Rigid-body truth and the seeded sensors."""

import math

import numpy as np
import pytest

from fmus.common import attitude as att
from fmus.common.errors import ConfigError, StepError
from fmus.orbit_env.rigid_body import RigidBody, validate_inertia
from fmus.orbit_env.truth import AttitudeTruthCore

FULL_INERTIA = np.array([[0.055, 0.001, 0.002], [0.001, 0.050, 0.0005], [0.002, 0.0005, 0.017]])
ORBIT = 5940  # s, one 730 km orbit


@pytest.mark.parametrize("inertia", [np.diag([0.055, 0.055, 0.017]), FULL_INERTIA])
def test_torque_free_body_conserves_energy_and_momentum_over_one_orbit(inertia):
    body = RigidBody(inertia)                         # default sub-step
    sigma, omega = (0.1, -0.2, 0.3), (0.05, -0.03, 0.02)
    e0 = body.energy(omega)
    sigma_N = att.mrp_to_dcm(sigma).T @ body.momentum_B(omega)   # momentum in N
    for _ in range(ORBIT):
        sigma, omega = body.propagate(sigma, omega, (0.0, 0.0, 0.0), 1.0)
        assert sigma[0] ** 2 + sigma[1] ** 2 + sigma[2] ** 2 <= 1.0
    de = abs(body.energy(omega) / e0 - 1)
    h_N = att.mrp_to_dcm(sigma).T @ body.momentum_B(omega)
    dh = abs(np.linalg.norm(h_N) / np.linalg.norm(sigma_N) - 1)
    # the inertial momentum vector itself is fixed too (a check on the kinematics)
    dh_dir = np.linalg.norm(h_N - sigma_N) / np.linalg.norm(sigma_N)
    assert de < 1e-9 and dh < 1e-9, (de, dh)
    assert dh_dir < 1e-7, dh_dir


def test_constant_torque_about_a_principal_axis_spins_up_linearly():
    body = RigidBody(np.diag([0.05, 0.06, 0.02]), max_substep=0.01)
    sigma, omega = body.propagate((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1e-3), 10.0)
    assert math.isclose(omega[2], 1e-3 * 10.0 / 0.02, rel_tol=1e-12)
    # angle = 1/2 alpha t^2 = 0.5 * 0.05 * 100 = 2.5 rad about z
    assert math.isclose(att.mrp_angle(np.array(sigma)), 2.5, rel_tol=1e-8)


def test_sub_steps_converge_at_fourth_order():
    start = ((0.1, 0.2, 0.3), (0.05, -0.03, 0.02))
    reference, _ = RigidBody(FULL_INERTIA, max_substep=0.01).propagate(*start, (0, 0, 0), 60.0)

    def error(substep):   # the sub-step set by max_substep alone (max_angle out of the way)
        sigma, _ = RigidBody(FULL_INERTIA, max_substep=substep, max_angle=1.0).propagate(
            *start, (0, 0, 0), 60.0)
        return att.mrp_angle(att.mrp_relative(np.array(sigma), np.array(reference)))
    e1, e2 = error(1.0), error(0.5)
    assert e1 < 1e-7 and 10 < e1 / e2 < 24, (e1, e2)


@pytest.mark.parametrize("inertia, words", [
    (np.array([[1, 0.1, 0], [0, 1, 0], [0, 0, 1.0]]), "not symmetric"),
    (np.diag([1.0, -1.0, 1.0]), "not positive definite"),
    (np.diag([1.0, 1.0, 3.0]), "triangle inequality"),
    (np.eye(2), "3x3"),
    (np.diag([1.0, np.nan, 1.0]), "non-finite"),
])
def test_bad_inertia_is_refused(inertia, words):
    with pytest.raises(ConfigError, match=words):
        validate_inertia(inertia)


def _run(core, steps, b_N=(2e-5, -1e-5, 3e-5)):
    """Every output of ``steps`` + 1 samples as arrays (copied at each sample)."""
    rows = [dict(core.sample(b_N))]
    rows += [dict(core.step(1.0, b_N)) for _ in range(steps)]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def test_same_seed_same_samples_other_seed_other_samples():
    a = _run(AttitudeTruthCore(seed=5, random_attitude_0=True), 50)
    b = _run(AttitudeTruthCore(seed=5, random_attitude_0=True), 50)
    c = _run(AttitudeTruthCore(seed=6, random_attitude_0=True), 50)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    assert not np.array_equal(a["omega_meas_B"], c["omega_meas_B"])
    assert not np.array_equal(a["sigma_BN"][0], c["sigma_BN"][0])


def test_gyro_noise_and_bias_statistics_match_their_parameters():
    noise = 1e-4
    core = AttitudeTruthCore(seed=1, gyro_noise_std=noise, gyro_bias_B=(1e-3, -2e-3, 0.5e-3),
                             gyro_bias_std=0.0)
    out = _run(core, 4000)
    err = out["omega_meas_B"] - out["omega_BN_B"] - out["gyro_bias_true_B"]
    n = len(err)
    assert np.allclose(out["gyro_bias_true_B"][0], [1e-3, -2e-3, 0.5e-3])
    assert np.all(np.abs(err.mean(axis=0)) < 4 * noise / math.sqrt(n)), err.mean(axis=0)
    assert np.all(np.abs(err.std(axis=0) / noise - 1) < 4 / math.sqrt(2 * n)), err.std(axis=0)


def test_drawn_gyro_bias_has_the_requested_spread():
    biases = np.array([AttitudeTruthCore(seed=s, gyro_bias_std=1e-3).bias for s in range(400)])
    assert abs(biases.std() / 1e-3 - 1) < 0.1, biases.std()


def test_gyro_random_walk_grows_as_square_root_of_time():
    rw = 1e-5
    finals = []
    for seed in range(200):
        core = AttitudeTruthCore(seed=seed, gyro_bias_std=0.0, gyro_rw_std=rw)
        core.sample((0, 0, 0))
        for _ in range(100):
            core.step(1.0, (0, 0, 0))
        finals.append(core.bias[0])
    assert abs(np.std(finals) / (rw * math.sqrt(100.0)) - 1) < 0.15, np.std(finals)


def test_magnetometer_noise_statistics_and_frame():
    core = AttitudeTruthCore(seed=2, tam_noise_std=300e-9, tam_bias_B=(0.0, 1e-6, 0.0))
    b_N = (2e-5, -1e-5, 3e-5)
    out = _run(core, 3000, b_N)
    for k in (0, 1500, 3000):
        expected = att.mrp_to_dcm(out["sigma_BN"][k]) @ b_N
        assert np.allclose(out["B_B"][k], expected, atol=1e-18)
    err = out["B_meas_B"] - out["B_B"] - [0.0, 1e-6, 0.0]
    n = len(err)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * 300e-9 / math.sqrt(n))
    assert np.all(np.abs(err.std(axis=0) / 300e-9 - 1) < 4 / math.sqrt(2 * n)), err.std(axis=0)


def test_star_tracker_error_angle_statistics():
    st = math.radians(1 / 3600)
    out = _run(AttitudeTruthCore(seed=3, st_noise_std=st), 3000)
    angles = np.array([att.mrp_angle(att.mrp_relative(m, s))
                       for m, s in zip(out["sigma_BN_meas"], out["sigma_BN"])])
    # the error angle is the norm of a 3-D Gaussian: E[angle^2] = 3 st^2
    assert abs(math.sqrt(np.mean(angles ** 2)) / (math.sqrt(3) * st) - 1) < 0.05


def test_quaternion_output_matches_the_mrp():
    out = _run(AttitudeTruthCore(seed=4, random_attitude_0=True), 20)
    for q, s in zip(out["q_BN"], out["sigma_BN"]):
        assert np.allclose(q, att.mrp_to_quat(s), atol=1e-15)


def test_nan_inputs_raise_a_clear_error_and_do_not_advance():
    core = AttitudeTruthCore(seed=1)
    core.sample((1e-5, 0, 0))
    before = core.sigma
    with pytest.raises(StepError, match=r"input B_N\[2\] is nan"):
        core.step(1.0, (1e-5, float("nan"), 0.0))
    with pytest.raises(StepError, match=r"torque_B\[1\]"):
        core.step(1.0, (1e-5, 0, 0), (float("inf"), 0, 0))
    assert core.sigma == before


@pytest.mark.parametrize("params, words", [
    (dict(gyro_noise_std=-1.0), "gyro_noise_std"),
    (dict(seed=-3), "seed"),
    (dict(sigma_BN_0=(0.1, 0.2)), "sigma_BN_0 must have 3"),
    (dict(max_substep=0.0), "max_substep"),
    (dict(gyro_nosie_std=1.0), "unknown AttitudeTruth parameter"),
])
def test_bad_parameters_are_refused(params, words):
    with pytest.raises(ConfigError, match=words):
        AttitudeTruthCore(**params)


def _turned_error(inertia, omega, h, steps, rng):
    """Attitude error [rad] of the default integrator after ``steps`` steps of ``h`` [s], against
    the same RK4 with sub-steps ten times shorter (0.005 rad each), from a random attitude."""
    sigma0 = tuple(att.random_mrp(rng))
    body = RigidBody(inertia)
    fine = RigidBody(inertia, max_angle=0.005, max_substeps=10**7)
    a = b = (sigma0, tuple(omega))
    for _ in range(steps):
        a = body.propagate(*a, (0.0, 0.0, 0.0), h)
        b = fine.propagate(*b, (0.0, 0.0, 0.0), h)
    return att.mrp_angle(att.mrp_relative(np.array(a[0]), np.array(b[0])))


@pytest.mark.parametrize("rate", [0.06, 3.0, 10.0, 100.0, 300.0])
@pytest.mark.parametrize("inertia", [np.diag([0.055, 0.055, 0.017]), FULL_INERTIA])
def test_the_attitude_is_held_to_1e_7_rad_per_radian_turned_at_any_rate(rate, inertia):
    """The sub-step follows |omega|: at most 0.05 rad per sub-step (the fixed 0.5 s sub-step was
    up to 1.7 deg off after one step at 3 rad/s and diverged at 100 rad/s)."""
    rng = np.random.default_rng(int(rate * 100))
    h, steps = (1.0, 3) if rate < 100 else (0.1, 3)
    for _ in range(2):
        axis = rng.normal(size=3)
        omega = rate * axis / np.linalg.norm(axis)
        error = _turned_error(inertia, omega, h, steps, rng)
        assert error / (rate * h * steps) < 1e-7, (rate, error)


def test_a_fast_spin_about_a_principal_axis_turns_by_exactly_omega_t():
    """The issue's --set truth.omega_BN_B_0=[100,0,0]: the attitude turns 100 rad a second about
    x (it collapsed to the identity with the fixed sub-step)."""
    body = RigidBody(np.diag([0.055, 0.055, 0.017]))
    sigma, omega = (0.0, 0.0, 0.0), (100.0, 0.0, 0.0)
    for k in range(1, 4):
        sigma, omega = body.propagate(sigma, omega, (0.0, 0.0, 0.0), 1.0)
        expected = att.mrp_switch(np.array([math.tan(100.0 * k / 4.0), 0.0, 0.0]))
        angle = att.mrp_angle(att.mrp_relative(np.array(sigma), expected))
        assert angle < 1e-6 and omega == (100.0, 0.0, 0.0), (k, angle, sigma)


def test_the_paper_rate_keeps_two_sub_steps_and_a_rate_past_the_limit_is_refused():
    body = RigidBody(np.diag([0.055, 0.055, 0.017]))
    assert body.substeps((0.05, -0.03, 0.02), (0.0, 0.0, 0.0), 1.0) == 2     # as before
    assert body.substeps((3.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0) == 60
    with pytest.raises(StepError, match="more than the limit of 100000: use a shorter step_size"):
        body.propagate((0.0, 0.0, 0.0), (6000.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)
    assert body.substeps((6000.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5) == 60000
