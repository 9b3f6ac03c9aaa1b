"""MRP, DCM and quaternion math against scipy's Rotation and hand-derived values."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fmus.common import attitude as att

rng = np.random.default_rng(42)
SIGMAS = [att.random_mrp(rng) for _ in range(50)]


@pytest.mark.parametrize("sigma", SIGMAS[:20])
def test_dcm_is_the_transpose_of_scipys_active_matrix(sigma):
    # scipy's as_matrix() rotates vectors actively; [BN] maps N components into B: its transpose
    expected = Rotation.from_mrp(sigma).as_matrix().T
    assert np.abs(att.mrp_to_dcm(sigma) - expected).max() < 1e-14


@pytest.mark.parametrize("sigma", SIGMAS[:20])
def test_quaternion_matches_scipy_scalar_last(sigma):
    q = att.mrp_to_quat(sigma)
    expected = Rotation.from_mrp(sigma).as_quat()
    expected = expected if expected[3] >= 0 else -expected
    assert np.abs(q - expected).max() < 1e-14
    assert np.abs(att.quat_to_mrp(q) - sigma).max() < 1e-14


def test_hand_derived_mrp_values():
    # 90 deg about z: sigma = tan(22.5 deg) e3; [BN] takes N's x axis to B's -y components
    sigma = np.array([0.0, 0.0, math.tan(math.radians(22.5))])
    assert np.allclose(att.mrp_to_dcm(sigma) @ [1.0, 0, 0], [0, -1.0, 0], atol=1e-15)
    assert np.allclose(att.mrp_to_quat(sigma), [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    assert math.isclose(att.mrp_angle(sigma), math.pi / 2)


@pytest.mark.parametrize("sigma", SIGMAS[:20])
def test_dcm_to_mrp_round_trip(sigma):
    assert np.abs(att.dcm_to_mrp(att.mrp_to_dcm(sigma)) - sigma).max() < 1e-13


def test_dcm_to_quat_covers_all_four_shepperd_branches():
    for axis in np.eye(3):
        for angle in (0.1, 3.0):
            sigma = math.tan(angle / 4) * axis
            assert np.allclose(att.dcm_to_mrp(att.mrp_to_dcm(sigma)), sigma, atol=1e-13)


def test_shadow_set_is_the_same_attitude_and_switch_bounds_the_norm():
    sigma = np.array([0.8, -0.7, 0.4])          # |sigma| > 1
    shadow = att.mrp_shadow(sigma)
    assert np.allclose(att.mrp_to_dcm(shadow), att.mrp_to_dcm(sigma), atol=1e-14)
    switched = att.mrp_switch(sigma)
    assert np.linalg.norm(switched) <= 1.0
    assert np.allclose(switched, shadow)
    small = np.array([0.1, 0.2, 0.3])
    assert att.mrp_switch(small) is small or np.array_equal(att.mrp_switch(small), small)
    # 270 deg about x is returned as -90 deg about x
    sigma_270 = math.tan(math.radians(270) / 4) * np.array([1.0, 0, 0])
    assert np.allclose(att.mrp_switch(sigma_270), [-math.tan(math.radians(22.5)), 0, 0])


@pytest.mark.parametrize("i", range(10))
def test_compose_matches_matrix_product(i):
    s1, s2 = SIGMAS[2 * i], SIGMAS[2 * i + 1]
    composed = att.mrp_compose(s1, s2)
    assert np.abs(att.mrp_to_dcm(composed) - att.mrp_to_dcm(s2) @ att.mrp_to_dcm(s1)).max() < 1e-13
    assert np.linalg.norm(composed) <= 1.0 + 1e-15
    relative = att.mrp_relative(composed, s1)
    assert np.abs(att.mrp_to_dcm(relative) - att.mrp_to_dcm(s2)).max() < 1e-13


def test_compose_through_the_singular_denominator():
    s = np.array([1.0, 0.0, 0.0])               # 180 deg about x; twice is 360 deg
    assert np.allclose(att.mrp_to_dcm(att.mrp_compose(s, s)), np.eye(3), atol=1e-12)


@pytest.mark.parametrize("sigma", SIGMAS[:10])
def test_mrp_rotate_equals_dcm_product(sigma):
    v = rng.standard_normal(3)
    assert np.abs(np.array(att.mrp_rotate(sigma, v)) - att.mrp_to_dcm(sigma) @ v).max() < 1e-14


@pytest.mark.parametrize("sigma", SIGMAS[:10])
def test_kinematics_matrix_against_finite_difference_of_the_dcm(sigma):
    # d[BN]/dt = -[omega x][BN]  with  sigma_dot = 1/4 [B(sigma)] omega
    omega = rng.standard_normal(3) * 0.1
    h = 1e-6
    sigma_dot = 0.25 * att.mrp_kinematics(sigma) @ omega
    numeric = (att.mrp_to_dcm(sigma + h * sigma_dot) - att.mrp_to_dcm(sigma - h * sigma_dot)) / (2 * h)
    analytic = -att.tilde(omega) @ att.mrp_to_dcm(sigma)
    assert np.abs(numeric - analytic).max() < 1e-8


def test_rotation_vector_and_angle():
    phi = np.array([0.3, -0.2, 0.1])
    sigma = att.rotvec_to_mrp(phi)
    assert np.allclose(sigma, Rotation.from_rotvec(phi).as_mrp(), atol=1e-15)
    assert math.isclose(att.mrp_angle(sigma), np.linalg.norm(phi), rel_tol=1e-12)


def test_random_mrp_is_uniform_enough():
    r = np.random.default_rng(1)
    angles = np.array([att.mrp_angle(att.random_mrp(r)) for _ in range(4000)])
    # uniform rotations: P(angle <= x) = (x - sin x) / pi, so the median solves x - sin x = pi/2
    median = 2.3099                             # rad, 132.35 deg
    assert abs(np.median(angles) - median) < 0.03, np.median(angles)
    assert abs(np.mean(angles <= math.pi / 2) - (math.pi / 2 - 1) / math.pi) < 0.02
