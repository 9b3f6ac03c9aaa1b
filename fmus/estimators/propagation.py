"""The attitude filters' process models: the gyro-driven kinematics with their exact transition
matrices, for the two error coordinates the filters keep (paper Eq. 9, 11-12).

State: the MRP sigma_BN, the gyro bias b [rad/s] and the parts' states after them (an albedo
scale, photodiode calibrations: constant over a step, each a random walk of its own). Over a step
of ``dt`` the body turns by the rotation vector phi of the gyro samples less the bias
(:func:`fmus.estimators.rotation.rotation_increment`); the bias is a random walk.

- :class:`AdditiveMrp` (``method = "ekf"``, the paper's EKF on MRPs): the covariance is that of
  the MRP itself. sigma_k+1 = sigma_k (+) m(phi) (the composition without the shadow switch, so
  that it is continuous), and the transition matrix is its exact derivative:
  Phi_ss = d(sigma (+) m)/d sigma, Phi_sb = d(sigma (+) m)/d m  dm/dphi  dphi/db.
- :class:`Multiplicative` (``method = "mekf"``): the covariance is that of the body-frame rotation
  error dtheta (the truth is the estimate turned by dtheta). dtheta_k+1 = C(phi) dtheta_k +
  J_r(phi) dphi/db db, with C(phi) the rotation matrix of the step's turn and J_r the right
  Jacobian of the rotation vector.

Process noise: the gyro's white noise is an angle error of ``gyro_noise_std`` dt per axis and step
(a per-sample noise), entering through the same derivative as phi: Q = (sigma_g dt)^2 L L^T with
L = d sigma_k+1 / d phi (additive) or J_r (multiplicative); the bias random walk adds
``bias_rw_std``^2 dt. A gyro sample that is missing (NaN) is replaced by the last one held; the
rate may change meanwhile, by ``rate_accel_std`` [rad/s^2] per axis and second, which adds
(a (tau dt + dt^2 / 2))^2 per axis over a step that starts tau seconds after the last good sample.
"""

import math

import numpy as np

from ..common.attitude import (mrp_compose_tuple, mrp_kinematics, mrp_of_rotation_vector,
                               mrp_to_dcm)
from .rotation import (IDENTITY3, increment_bias_jacobian, matmul3, mrp_compose_jacobians,
                       mrp_of_rotation_vector_jacobian, rotation_gain, rotation_increment,
                       shadow_switch, so3_right_jacobian, turn_attitude_rows)


def _attitude_rows(Phi_ss, Phi_sb):
    """(3, 6) [Phi_ss Phi_sb], the attitude rows of the transition matrix (its bias rows are
    [0 I]), from two 3x3 nested lists."""
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = Phi_ss
    (d0, d1, d2), (e0, e1, e2), (f0, f1, f2) = Phi_sb
    return np.fromiter((a0, a1, a2, d0, d1, d2, b0, b1, b2, e0, e1, e2, c0, c1, c2, f0, f1, f2),
                       float, 18).reshape(3, 6)


class AdditiveMrp:
    """The EKF on MRPs: error coordinates d sigma, d b, ... (additive)."""

    name = "ekf"
    multiplicative = False

    @staticmethod
    def transition(sigma, bias, omega_start, omega_end, dt):
        """(sigma_k+1 (3 floats, not switched), the attitude rows (3, 6) [Phi_ss Phi_sb] of the
        transition matrix Phi (its bias rows are [0 I]), L (3, 3)
        nested list = d sigma_k+1 / d phi) of a step of ``dt`` [s] with the gyro samples at
        both ends [rad/s]."""
        phi, _ = rotation_increment(bias, omega_start, omega_end, dt)
        m, dm = mrp_of_rotation_vector_jacobian(*phi)
        s_new, Ja, Jb = mrp_compose_jacobians(sigma, m)
        L = matmul3(Jb, dm)
        return s_new, _attitude_rows(Ja, matmul3(L, increment_bias_jacobian(
            omega_start, omega_end, dt))), L

    @staticmethod
    def gain(sigma):
        """G = d theta / d sigma (nested list): the factor that turns a measurement's rows on the
        body-frame rotation into rows on the MRP."""
        return rotation_gain(*sigma.tolist()) if isinstance(sigma, np.ndarray) \
            else rotation_gain(*sigma)

    @staticmethod
    def plus(sigma, d):
        """The attitude corrected by ``d`` (3,): sigma + d (switched afterwards by finish)."""
        return np.asarray(sigma) + d

    @staticmethod
    def finish(sigma, P):
        """(sigma, P) with |sigma| <= 1: the shadow set taken and P mapped where needed."""
        return shadow_switch(sigma, P)

    @staticmethod
    def initial_std(theta0):
        """1-sigma of each attitude coordinate for an initial error ``theta0`` [rad] about an
        unknown axis: the MRP of a rotation theta is about theta / 4."""
        return theta0 / 4.0

    @staticmethod
    def mrp_covariance(sigma, P_att):
        """(3, 3) covariance of the MRP: the attitude block itself."""
        return P_att


class Multiplicative(AdditiveMrp):
    """The multiplicative EKF: error coordinates dtheta (body-frame rotation), d b, ..."""

    name = "mekf"
    multiplicative = True

    @staticmethod
    def transition(sigma, bias, omega_start, omega_end, dt):
        """(sigma_k+1 (3 floats, |sigma| <= 1), the attitude rows (3, 6) of Phi, L = J_r(phi)
        (nested list))."""
        phi, _ = rotation_increment(bias, omega_start, omega_end, dt)
        m, _ = mrp_of_rotation_vector_jacobian(*phi)
        s_new = mrp_compose_tuple(tuple(sigma), m)
        Jr = so3_right_jacobian(*phi)
        C = mrp_to_dcm(m).tolist()
        return s_new, _attitude_rows(C, matmul3(Jr, increment_bias_jacobian(
            omega_start, omega_end, dt))), Jr

    @staticmethod
    def gain(sigma):
        return IDENTITY3

    @staticmethod
    def plus(sigma, d):
        """The attitude turned by the body-frame rotation ``d`` (3,) [rad]."""
        return np.array(mrp_compose_tuple(tuple(map(float, sigma)),
                                          mrp_of_rotation_vector(*map(float, d))))

    @staticmethod
    def finish(sigma, P):
        return (sigma if isinstance(sigma, np.ndarray) else np.array(sigma)), P

    @staticmethod
    def initial_std(theta0):
        """An error of theta0 about a random axis is theta0 / sqrt(3) per axis."""
        return theta0 / 3.0 ** 0.5

    @staticmethod
    def mrp_covariance(sigma, P_att):
        """(3, 3) covariance of the MRP from the rotation error's: B P_theta B^T / 16."""
        B = mrp_kinematics(sigma)
        return B @ P_att @ B.T / 16.0


PROPAGATORS = {"ekf": AdditiveMrp, "mekf": Multiplicative}


def propagate(propagator, sigma, bias, P, omega_start, omega_end, dt, gyro_noise_std,
              bias_rw_std, q_rates=None, hold_var=0.0):
    """(sigma (3,), P) after a step of ``dt`` [s]: the state turned by the gyro samples (less the
    bias) and P = Phi P Phi^T + Q on the attitude and bias blocks; the states after them (n > 6)
    are constant, their cross-covariances carried, and ``q_rates`` (n - 6,) [variance per s] their
    random walks. ``hold_var`` [rad^2]: the extra angle variance per axis of a held gyro sample."""
    s_new, M, L = propagator.transition(_floats(sigma), _floats(bias), omega_start, omega_end,
                                        dt)
    # Phi P Phi^T with Phi = [[M], [0 I]] (M = [Phi_ss Phi_sb]): only the attitude rows and
    # columns change (kept symmetric to the last bit)
    n = P.shape[0]
    if n == 6:
        P = turn_attitude_rows(P.copy(), M)
    else:                                 # in place: the filter's own covariance
        turn_attitude_rows(P, M)
        if q_rates is not None:
            P.flat[6 * (n + 1)::n + 1] += q_rates * dt
    # the gyro noise through L: Q = c L L^T, c = (sigma_g dt)^2 + hold_var
    c = (gyro_noise_std * dt) ** 2 + hold_var
    (l0, l1, l2), (l3, l4, l5), (l6, l7, l8) = L
    q01 = c * (l0 * l3 + l1 * l4 + l2 * l5)
    q02 = c * (l0 * l6 + l1 * l7 + l2 * l8)
    q12 = c * (l3 * l6 + l4 * l7 + l5 * l8)
    P[:3, :3] += np.array(((c * (l0 * l0 + l1 * l1 + l2 * l2), q01, q02),
                           (q01, c * (l3 * l3 + l4 * l4 + l5 * l5), q12),
                           (q02, q12, c * (l6 * l6 + l7 * l7 + l8 * l8))))
    q_bias = bias_rw_std * bias_rw_std * dt
    P[3, 3] += q_bias
    P[4, 4] += q_bias
    P[5, 5] += q_bias
    return propagator.finish(s_new, P)


def _floats(v):
    """A 3-vector as a tuple of Python floats (their arithmetic is cheaper than numpy's scalars)."""
    return tuple(v.tolist()) if isinstance(v, np.ndarray) else tuple(map(float, v))


def hold_variance(rate_accel_std, held_for, dt):
    """[rad^2] per axis: the angle variance a held gyro sample adds over a step of ``dt`` [s] that
    starts ``held_for`` [s] after the last good sample, for a rate that changes by
    ``rate_accel_std`` [rad/s^2] per axis: (a (tau dt + dt^2 / 2))^2."""
    a = rate_accel_std * (held_for * dt + 0.5 * dt * dt)
    return a * a
