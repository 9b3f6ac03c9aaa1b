"""Attitude filters (paper Sec. III): EKF on MRPs with gyro bias, SVD (Wahba), SVD-aided EKF.

State x = (sigma_BN, b): the MRP of B relative to N and the gyro bias [rad/s]. The kinematics are
driven by the gyro (omega = omega_meas - b, linear between two samples); the bias is a random walk.

Measurements:
- CSS, per photodiode (``css_measurement = "photodiodes"``, the default): each lit photodiode's
  current less the albedo removed from it against k g_i (n_i . s_B) + bias_i, with
  s_B = [BN(sigma)] sHat_N (:func:`photodiode_update_rows`). Summing the currents first (Eq. 25)
  pours the albedo and the noise of the photodiodes the sun does not light into the sun vector;
  most of the albedo falls on those.
- CSS, as the paper's corrected vector y_corr (``"vector"``) against the constellation's model of
  it, h(sigma) = k M(s_B) s_B (:mod:`fmus.estimators.css_model`). A normalised y is not the sun
  direction (about 6.5 deg off on average for the paper's layout).
- TAM: h(sigma) = [BN(sigma)] B_N.
Both Jacobians use d([BN] v)/d sigma = [w x] 4 B(sigma)^T / (1 + |sigma|^2)^2 with w = [BN] v.

The MRP switches to its shadow set when |sigma| > 1; the covariance follows with
J = d sigma_s / d sigma = (2 sigma sigma^T - |sigma|^2 I) / |sigma|^4 (Karlgaard & Schaub 2009).

SVD solves Wahba's problem (Eq. 21) for the TAM field direction and the CSS sun direction (the
weighted least-squares fit of the photodiode currents, :class:`SunFromCurrents`, or the inversion
of the vector model, :class:`SunFromCss`); its error covariance is the inverse of the summed
information, a_j (I - b_j b_j^T) for an isotropic direction error (the TAM), the full tangent
covariance for the sun (:func:`sun_information`). The SVD-aided EKF uses that
solution as a direct MRP measurement, H = [I 0], R = 1/16 B P_theta B^T (Eq. 22-24).

Functions are free and pure so that the tests can check them one by one against independent
derivations; :class:`AttitudeFilterCore` strings them together.
"""

import math

import numpy as np
from scipy.linalg.lapack import dposv as _dposv, dpotrf as _dpotrf

from ..common.attitude import (dcm_to_quat, mrp_compose_tuple, mrp_kinematics,
                               mrp_of_rotation_vector, mrp_rotate, mrp_to_dcm,
                               quat_to_mrp)
from ..common.errors import ConfigError
from ..common.state import Stateful
from ..css_albedo.constellation import in_field_of_view
from .ar import clipped_gaussian
from .css_model import (SunFromCss, SunFromCurrents, flux_factor, photodiode_rows,
                        vector_and_jacobian)
from .onboard_albedo import albedo_rows

METHODS = ("auto", "ekf", "mekf", "svd", "svd_ekf")


def resolve_method(method, albedo_in_model):
    """The filter ``method="auto"`` stands for: the multiplicative EKF when the albedo is in the
    measurement model (its covariance keeps the rotation about the sun line unobservable until the
    albedo informs it; the EKF on MRPs does not, docs/albedo-signal.md), otherwise the paper's EKF
    on MRPs. Any other method is returned as given."""
    if method != "auto":
        return method
    return "mekf" if albedo_in_model else "ekf"
SENSORS = ("tam_css", "css", "tam")
CSS_MEASUREMENTS = ("photodiodes", "vector")


# --- kinematics and Jacobians -----------------------------------------------------------------
# The per-step path works on 3x3 nested lists of floats: numpy's per-call cost exceeds the
# arithmetic of matrices this small. The public functions return arrays for the tests.
def _tilde(w1, w2, w3):
    return np.array([[0.0, -w3, w2], [w3, 0.0, -w1], [-w2, w1, 0.0]])


def _cross_rows(w, G):
    """[w x] G for a 3-vector ``w`` and a 3x3 nested list ``G`` (nested list)."""
    w1, w2, w3 = w
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = G
    return [[w2 * c0 - w3 * b0, w2 * c1 - w3 * b1, w2 * c2 - w3 * b2],
            [w3 * a0 - w1 * c0, w3 * a1 - w1 * c1, w3 * a2 - w1 * c2],
            [w1 * b0 - w2 * a0, w1 * b1 - w2 * a1, w1 * b2 - w2 * a2]]


def _matmul3(A, B):
    """A B for 3x3 nested lists."""
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return [[a0 * b00 + a1 * b10 + a2 * b20, a0 * b01 + a1 * b11 + a2 * b21,
             a0 * b02 + a1 * b12 + a2 * b22] for a0, a1, a2 in A]


def _rotation_gain(s1, s2, s3):
    """G = 4 B(sigma)^T / (1 + |sigma|^2)^2 (nested list): a change d sigma turns B by the angle
    G d sigma."""
    ss = s1 * s1 + s2 * s2 + s3 * s3
    k = 4.0 / ((1.0 + ss) * (1.0 + ss))
    c = (1.0 - ss) * k
    k2 = 2.0 * k
    return [[c + k2 * s1 * s1, k2 * (s1 * s2 + s3), k2 * (s1 * s3 - s2)],
            [k2 * (s2 * s1 - s3), c + k2 * s2 * s2, k2 * (s2 * s3 + s1)],
            [k2 * (s3 * s1 + s2), k2 * (s3 * s2 - s1), c + k2 * s3 * s3]]


def rotated_jacobian(sigma, v_N):
    """(3, 3) d([BN(sigma)] v_N)/d sigma = [w x] G with w = [BN] v_N."""
    s = tuple(map(float, sigma))
    w = mrp_rotate(s, tuple(map(float, v_N)))
    return np.array(_cross_rows(w, _rotation_gain(*s)))


def css_measurement(constellation, sigma, sHat_N, factor):
    """(h (3,) [A], H (3, 3) [A]) of the CSS vector model h(sigma) = k M(s) s, s = [BN] sHat_N:
    dh/d sigma = k M [s x] G (the lit set is constant away from field-of-view edges)."""
    s = tuple(map(float, sigma))
    s_B = mrp_rotate(s, tuple(map(float, sHat_N)))
    h, M = vector_and_jacobian(constellation, s_B, factor)
    return np.array(h), np.array(_matmul3(M, _cross_rows(s_B, _rotation_gain(*s))))


def kinematics_jacobian(sigma, omega):
    """(3, 3) d sigma_dot / d sigma of sigma_dot = 1/4 B(sigma) omega."""
    s = np.asarray(sigma, dtype=float)
    w = np.asarray(omega, dtype=float)
    return 0.5 * (np.outer(s, w) - np.outer(w, s) - _tilde(*w) + (s @ w) * np.eye(3))


def shadow_switch(sigma, P):
    """(sigma, P) after switching to the shadow set when |sigma| > 1, else unchanged."""
    is_array = isinstance(sigma, np.ndarray)
    s1, s2, s3 = sigma.tolist() if is_array else map(float, sigma)
    ss = s1 * s1 + s2 * s2 + s3 * s3
    if ss <= 1.0:
        return (sigma if is_array else _array((s1, s2, s3))), P
    s = np.array([s1, s2, s3])
    J = (2.0 * np.outer(s, s) - ss * np.eye(3)) / (ss * ss)
    P = P.copy()
    P[:3, :3] = J @ P[:3, :3] @ J.T
    P[:3, 3:] = J @ P[:3, 3:]
    P[3:, :3] = P[:3, 3:].T
    return -s / ss, P


def rotation_increment(bias, omega_start, omega_end, dt):
    """(phi, mean rate): the rotation vector [rad] the body turns by over ``dt`` [s] with the
    gyro samples ``omega_start``, ``omega_end`` [rad/s] less ``bias`` at both ends, rate linear
    between them: phi = (w0 + w1) dt / 2 + (w0 x w1) dt^2 / 12 (3 floats each)."""
    b1, b2, b3 = map(float, bias)
    o0 = tuple(map(float, omega_start))
    o1 = tuple(map(float, omega_end))
    a1, a2, a3 = o0[0] - b1, o0[1] - b2, o0[2] - b3
    c1, c2, c3 = o1[0] - b1, o1[1] - b2, o1[2] - b3
    m1, m2, m3 = 0.5 * (a1 + c1), 0.5 * (a2 + c2), 0.5 * (a3 + c3)
    k = dt * dt / 12.0
    return ((m1 * dt + k * (a2 * c3 - a3 * c2), m2 * dt + k * (a3 * c1 - a1 * c3),
             m3 * dt + k * (a1 * c2 - a2 * c1)), (m1, m2, m3))


def propagate_multiplicative(sigma, bias, P, omega_start, omega_end, dt, gyro_noise_std,
                             bias_rw_std):
    """The multiplicative EKF's propagation: the attitude as in :func:`propagate`, the covariance
    of the body-frame rotation error dtheta (the truth is the estimate turned by dtheta) and the
    bias error. The body turns by phi over the step, so dtheta_k+1 = C(phi) dtheta_k - dt db:
    Phi = [[C(phi), -dt I], [0, I]] with C(phi) the rotation matrix of phi; Q as in propagate
    (an angle error of gyro_noise_std dt per step). A rotation about a direction fixed in N stays
    a rotation about it, whatever the estimate: what the measurements cannot see (the rotation
    about the sun line, CSS alone) stays unseen. Returns (sigma (3,), P), sigma switched to
    |sigma| <= 1 (P, in body-frame angles, does not change with the MRP set)."""
    phi, _ = rotation_increment(bias, omega_start, omega_end, dt)
    s_new = mrp_compose_tuple(tuple(map(float, sigma)), mrp_of_rotation_vector(*phi))
    Phi = np.eye(6)
    Phi[:3, :3] = mrp_to_dcm(mrp_of_rotation_vector(*phi))
    Phi[:3, 3:] = -dt * np.eye(3)
    q_att = (gyro_noise_std * dt) ** 2
    q_bias = bias_rw_std ** 2 * dt
    return np.array(s_new), _propagate_covariance(Phi, P, (q_att,) * 3 + (q_bias,) * 3)


def propagate(sigma, bias, P, omega_start, omega_end, dt, gyro_noise_std, bias_rw_std):
    """Propagate the state and covariance over ``dt`` [s] with the gyro samples at both ends.

    The rate omega(t) - bias is linear between the samples, w0 to w1; the body turns by the
    rotation vector phi = (w0 + w1) dt / 2 + (w0 x w1) dt^2 / 12 (the mean rate and the coning
    term of phi_dot = omega + phi x omega / 2, exact for a constant rate). The covariance uses
    Phi = exp(A dt) to second order and Q from the gyro noise (an angle error of
    gyro_noise_std dt per step; 1/16 B B^T = (1 + s^2)^2 / 16 I) and the bias random walk
    (bias_rw_std^2 dt). ``P`` is (6, 6), or (n, n) with states after the bias that the kinematics
    leave alone (their own process noise is the caller's). Returns (sigma (3,), P), sigma switched
    to the shadow set (and P mapped) when |sigma| > 1.
    """
    phi, (m1, m2, m3) = rotation_increment(bias, omega_start, omega_end, dt)
    s1, s2, s3 = map(float, sigma)
    s_new = mrp_compose_tuple((s1, s2, s3), mrp_of_rotation_vector(*phi))
    sw = s1 * m1 + s2 * m2 + s3 * m3
    ss = s1 * s1 + s2 * s2 + s3 * s3
    c = 1.0 - ss
    h, q = 0.5 * dt, -0.25 * dt
    # the top rows of A dt = [[A11, A12], [0, 0]]: A11 = dt d sigma_dot / d sigma
    # = dt/2 (s w^T - w s^T - [w x] + (s . w) I), A12 = dt d sigma_dot / d bias = -dt/4 B;
    # Phi = I + A dt + (A dt)^2 / 2 has the top rows [I 0] + A_top + A11 A_top / 2, then [0 I]
    r0 = (h * sw, h * (s1 * m2 - m1 * s2 + m3), h * (s1 * m3 - m1 * s3 - m2),
          q * (c + 2 * s1 * s1), q * 2 * (s1 * s2 - s3), q * 2 * (s1 * s3 + s2))
    r1 = (h * (s2 * m1 - m2 * s1 - m3), h * sw, h * (s2 * m3 - m2 * s3 + m1),
          q * 2 * (s2 * s1 + s3), q * (c + 2 * s2 * s2), q * 2 * (s2 * s3 - s1))
    r2 = (h * (s3 * m1 - m3 * s1 + m2), h * (s3 * m2 - m3 * s2 - m1), h * sw,
          q * 2 * (s3 * s1 - s2), q * 2 * (s3 * s2 + s1), q * (c + 2 * s3 * s3))
    flat = []
    for i, own in enumerate((r0, r1, r2)):
        a0, a1, a2 = 0.5 * own[0], 0.5 * own[1], 0.5 * own[2]
        row = [own[j] + a0 * r0[j] + a1 * r1[j] + a2 * r2[j] for j in range(6)]
        row[i] += 1.0
        flat += row
    Phi = _fromiter(flat + _PHI_BOTTOM, float, 36).reshape(6, 6)
    q_att = (gyro_noise_std * dt * (1.0 + ss) / 4.0) ** 2
    q_bias = bias_rw_std ** 2 * dt
    P_new = _propagate_covariance(Phi, P, (q_att, q_att, q_att, q_bias, q_bias, q_bias))
    # the composition returns |sigma| <= 1; P follows sigma's continuous path, so a set switched
    # there (the far set is the nearer one to where sigma started) is undone and switched here
    # with the covariance mapping
    n1, n2, n3 = s_new
    nn = n1 * n1 + n2 * n2 + n3 * n3
    near = (n1 - s1) ** 2 + (n2 - s2) ** 2 + (n3 - s3) ** 2
    far = (-n1 / nn - s1) ** 2 + (-n2 / nn - s2) ** 2 + (-n3 / nn - s3) ** 2 if nn > 0 else near
    if far < near:
        s_new = (-n1 / nn, -n2 / nn, -n3 / nn)
    return shadow_switch(s_new, P_new)


def _propagate_covariance(Phi, P, q):
    """Phi P Phi^T + diag(q) on the first 6 states; further states (an albedo scale) are
    constant over the step and only their cross-covariances are carried."""
    if P.shape[0] == 6:
        P_new = Phi @ P @ Phi.T
        P_new.flat[_DIAG] += q
        return P_new
    P_new = P.copy()
    P_new[:6, :6] = Phi @ P[:6, :6] @ Phi.T
    P_new[:6, 6:] = Phi @ P[:6, 6:]
    P_new[6:, :6] = P_new[:6, 6:].T
    P_new[range(6), range(6)] += q
    return P_new


_PHI_BOTTOM = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0,
               0.0, 0.0, 0.0, 0.0, 0.0, 1.0]          # the rows [0 I] of Phi, flat
_fromiter = np.fromiter
_DIAG = np.array([0, 7, 14, 21, 28, 35])          # flat indices of the diagonal of a 6x6
_ZERO3 = (0.0, 0.0, 0.0)
_IDENTITY3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
_H_ATTITUDE = np.eye(3)          # the SVD-aided EKF's H = [I 0] (kalman_update: on sigma only)
_array = np.array


def kalman_update(x, P, innovation, H, R, gate=0.0):
    """Kalman update P = (I - K H) P, symmetrised (the covariance is checked for positive
    definiteness after every step, see repair_covariance). Returns (x, P, accepted, d2) with d2
    the squared Mahalanobis distance; with ``gate`` > 0 an update whose d2 exceeds it is refused
    (x, P returned unchanged). ``H`` (m, k) acts on the first k states (k <= n; the columns of
    the others are zero, as the gyro bias's are). S is solved by its Cholesky factor (one LAPACK
    call) for [H P, innovation] at once."""
    m, k = H.shape
    rhs = np.empty((m, P.shape[0] + 1))
    HP = rhs[:, :-1]
    np.matmul(H, P[:k], out=HP)                  # H P = (P H^T)^T, P symmetric
    rhs[:, -1] = innovation
    S = HP[:, :k] @ H.T
    S += R
    _, solved, info = _dposv(S, rhs, overwrite_a=1)    # rhs (holding H P) is kept
    if info != 0:
        return x, P, False, math.inf
    d2 = float(innovation @ solved[:, -1])
    if gate > 0.0 and d2 > gate:
        return x, P, False, d2
    W = solved[:, :-1]                           # S^-1 H P, so K = W^T
    x = x + innovation @ W                       # W^T innovation
    P = P - HP.T @ W                             # P - K S K^T = (I - K H) P
    P += P.T                                     # kept symmetric
    P *= 0.5
    return x, P, True, d2


def repair_covariance(P, floor=1e-14):
    """(P, repaired): P symmetrised, and its eigenvalues raised to ``floor`` if any fell below
    (a Cholesky factorisation decides: it exists exactly when P is positive definite)."""
    if _dpotrf(P, lower=1, clean=0)[1] == 0:
        return P, False
    P = 0.5 * (P + P.T)
    values, vectors = np.linalg.eigh(P)
    values = np.maximum(values, floor)
    return (vectors * values) @ vectors.T, True


def wahba_svd(b_vectors, r_vectors, weights):
    """Solve Wahba's problem: (dcm_BN (3, 3), P_theta (3, 3)) for unit body vectors b_j, unit
    reference vectors r_j and weights a_j (inverse variances [1/rad^2]). P_theta is the covariance
    of the small body-frame rotation error of the solution, (sum_j a_j (I - b_j b_j^T))^-1."""
    b = np.asarray(b_vectors, dtype=float)
    r = np.asarray(r_vectors, dtype=float)
    a = np.asarray(weights, dtype=float)
    bw = b * a[:, None]
    U, _, Vt = np.linalg.svd(bw.T @ r)
    if _det3(U.tolist()) * _det3(Vt.tolist()) < 0.0:     # a proper rotation: flip the last axis
        U[:, 2] = -U[:, 2]
    info = np.diag([a.sum()] * 3) - bw.T @ b
    return U @ Vt, _inverse_sym3(info.tolist())


def _det3(m):
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _inverse_sym3(m):
    """(3, 3) inverse of a symmetric 3x3 given as nested lists (adjugate over determinant)."""
    (a, b, c), (_, e, f), (_, _, i) = m
    A, B, C = e * i - f * f, c * f - b * i, b * f - c * e
    det = a * A + b * B + c * C
    if det == 0.0:
        raise np.linalg.LinAlgError("singular information matrix (parallel vectors)")
    D, E, F = a * i - c * c, b * c - a * f, a * e - b * b
    return np.array([[A, B, C], [B, D, E], [C, E, F]]) / det


def attitude_error(sigma_est, sigma_true):
    """(angle [rad], rotation vector (3,) [rad] in B) of the estimate relative to the truth."""
    d = mrp_to_dcm(sigma_est) @ mrp_to_dcm(sigma_true).T
    q = dcm_to_quat(d)
    angle = 2.0 * math.atan2(float(np.linalg.norm(q[:3])), float(q[3]))
    vec = q[:3] * (angle / max(1e-300, math.sin(angle / 2.0))) if angle > 1e-12 else 2.0 * q[:3]
    return angle, vec


#: white-noise equivalent of an error correlated from step to step with coefficient rho = 0.94
#: (the albedo currents' step-to-step correlation along the paper trajectory, see
#: fmus.estimators.ar.PhotodiodeAlbedoCore): an error that persists over about 1 / (1 - rho) steps
#: weighs like (1 + rho) / (1 - rho) times its variance of white noise
_CORRELATED = (1.0 + 0.94) / (1.0 - 0.94)


def photodiode_update_rows(constellation, sigma, G, s_N, factor, currents, albedo, noise_var,
                           albedo_rel_std, margin):
    """The per-photodiode CSS measurement at the attitude ``sigma`` (3 floats): lists of the
    innovations e_i [A], Jacobian rows dh_i/dsigma (3 floats each) [A], variances R_i [A^2] and
    photodiode indices, for the photodiodes used, and the number skipped for a NaN current.

    z_i = I_i - I_albedo,i is compared with h_i = k g_i (n_i . s_B) + bias_i,
    dh_i/dsigma = k g_i n_i^T [s_B x] G. A photodiode is used when the predicted sun is inside its
    field of view by more than ``margin`` [rad] (the current jumps from k g_i cos(fov) to 0 at the
    edge, and the attitude is uncertain by about that much) and its current is positive (a clipped
    current cannot be a lit photodiode). The others carry no attitude information in this model.
    R_i = noise_var + c (albedo_rel_std I_albedo,i)^2: the photodiode noise and the uncertainty of
    the albedo removed, taken proportional to it; that error persists from step to step, and
    c = (1 + rho) / (1 - rho) = 32 (rho = 0.94) is its white-noise equivalent.
    """
    s_B = mrp_rotate(sigma, s_N)
    s1, s2, s3 = s_B
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = _cross_rows(s_B, G)
    innov, rows, var, used = [], [], [], []
    nan = 0
    for i, ((n1, n2, n3, _, fov, g, bias), current, removed) in enumerate(
            zip(photodiode_rows(constellation), currents, albedo)):
        if not (current == current and removed == removed):       # NaN
            nan += 1
            continue
        c = n1 * s1 + n2 * s2 + n3 * s3
        if current <= 0.0 or c < math.cos(min(math.pi, max(0.0, fov - margin))) or c <= 0.0:
            continue
        kg = factor * g
        innov.append(current - removed - bias - kg * c)
        rows.append((kg * (n1 * a0 + n2 * b0 + n3 * c0), kg * (n1 * a1 + n2 * b1 + n3 * c1),
                     kg * (n1 * a2 + n2 * b2 + n3 * c2)))
        var.append(noise_var + _CORRELATED * (albedo_rel_std * removed) ** 2)
        used.append(i)
    return innov, rows, var, used, nan


def photodiode_albedo_rows(constellation, sigma, G, s_N, factor, currents, I_alb, W, scale,
                           noise_std, model_var, margin):
    """The per-photodiode CSS measurement with the albedo in the model (``albedo_in_model``):
    (innovations (m,) [A], rows (m, 4): d h / d sigma (3) and d h / d scale [A], variances (m,)
    [A^2], photodiode indices (m,), the number skipped for a NaN current).

    Photodiode i reads I_i = max(0, mu_i + e_i), mu_i = k g_i (n_i . s_B) [in its FOV] + bias_i
    + scale I_alb,i(sigma), with I_alb and its Jacobian rows n_i^T [w_i x] G from the onboard
    model (``I_alb`` (k,), ``W`` (k, 3), :class:`fmus.estimators.onboard_albedo.OnboardAlbedo`)
    and e_i ~ N(0, noise_std^2): h_i is the clipped reading's mean, its rows are the slope
    Phi(mu_i / noise_std) times those of mu_i, and R_i its variance plus ``model_var`` (k,)
    [A^2], the onboard model's error. Used: every photodiode with a finite current that the sun
    lights or the onboard albedo reaches, except those whose field-of-view edge is within
    ``margin`` [rad] of the predicted sun (the current jumps there).
    """
    c_ = constellation
    I = np.asarray(currents, dtype=float)
    finite = np.isfinite(I)
    s_B = np.array(mrp_rotate(sigma, s_N))
    c = c_.normals_B @ s_B
    lit = in_field_of_view(c, c_.cos_fov)
    away = np.abs(np.arccos(np.clip(c, -1.0, 1.0)) - c_.fov) >= margin
    use = finite & away & (lit | (I_alb > 0.0))
    idx = np.flatnonzero(use)
    kg = factor * c_.i_max * c_.scale
    Gm = np.asarray(G)
    direct_rows = (kg * lit)[:, None] * (np.cross(c_.normals_B, s_B) @ Gm)
    mu = kg * c * lit + c_.bias + scale * I_alb
    mean, var, slope = clipped_gaussian(mu[idx], noise_std)
    rows = np.empty((idx.size, 4))
    rows[:, :3] = slope[:, None] * (direct_rows[idx] + scale * albedo_rows(
        c_.normals_B[idx], W[idx], Gm))
    rows[:, 3] = slope * I_alb[idx]
    return I[idx] - mean, rows, var + model_var[idx], idx, int((~finite).sum())


def sun_information(s_B, tangents, P_t):
    """(3, 3) nested list: the information on the body-frame rotation error from a sun direction
    ``s_B`` whose error has the covariance ``P_t`` (2x2) [rad^2] along ``tangents`` (t1, t2):
    [s x]^T T P_t^-1 T^T [s x] = sum_ij (P_t^-1)_ij u_i u_j^T with u_i = t_i x s (a sun direction
    says nothing about a rotation about itself)."""
    (p11, p12), (_, p22) = P_t
    det = p11 * p22 - p12 * p12
    n11, n12, n22 = p22 / det, -p12 / det, p11 / det
    s1, s2, s3 = s_B
    (a1, a2, a3), (b1, b2, b3) = tangents
    u = (a2 * s3 - a3 * s2, a3 * s1 - a1 * s3, a1 * s2 - a2 * s1)
    v = (b2 * s3 - b3 * s2, b3 * s1 - b1 * s3, b1 * s2 - b2 * s1)
    return [[n11 * u[i] * u[j] + n12 * (u[i] * v[j] + v[i] * u[j]) + n22 * v[i] * v[j]
             for j in range(3)] for i in range(3)]


class AttitudeFilterCore(Stateful):
    """One attitude estimator. Keywords (defaults in parentheses):

    ``method`` auto | ekf | mekf | svd | svd_ekf (auto: :func:`resolve_method`); ``sensors`` tam_css | css | tam (gyro + magnetometer only, the
    baseline); ``css_measurement`` photodiodes | vector: the currents of the photodiodes, each less
    the albedo removed from it, or the paper's summed vector y_corr (Eq. 25) less the albedo
    vector; ``constellation``; ``gyro_noise_std`` [rad/s] (1e-4); ``bias_rw_std``
    [rad/s/sqrt(s)] (1e-7); ``tam_noise_std`` [T] (300e-9); ``css_noise_std`` [A] (0.02) per
    photodiode; ``albedo_rel_std`` (1.0): 1-sigma uncertainty of the albedo current removed from
    a photodiode, relative to it (photodiode path); ``css_model_std`` [A] (0.03) per component of
    the vector for what the albedo correction leaves (vector path); ``gate`` (25, the squared
    Mahalanobis distance beyond which a measurement is refused: per photodiode and for the
    magnetometer, or the whole update on the vector path; 0 = off); ``init_error_deg`` (5) and
    ``seed``: the initial estimate is the reference attitude turned by this angle about a seeded
    random axis; ``bias_std0`` [rad/s] (1e-3) initial bias uncertainty; ``shadow_min`` (0.05) no
    sun update below this visible sun fraction.

    The albedo in the measurement model (``onboard``: an
    :class:`~fmus.estimators.onboard_albedo.OnboardAlbedo`; ekf or mekf on the photodiode path):
    a 7th state, the onboard albedo's scale (starts at 1 with ``albedo_scale_std0`` (0.3), a random walk
    of ``albedo_scale_rw_std`` [1/sqrt(s)] (0.012)); each photodiode's reading predicted with the
    onboard albedo at the estimated attitude (:func:`photodiode_albedo_rows`), its error
    ``albedo_model_rel_std`` (1.68) times the scaled onboard current. The three numbers were
    measured by examples/identify_onboard_albedo.py (the Table 1 lookup on 3 deg with the 12 deg
    edge against CERES 2018 clear sky along the paper trajectory, seed 1, 6000 s): the scale fitted
    per 100 s spreads by 0.28 and changes by 0.012 / sqrt(s); after it the relative error is 0.126
    RMS with a step-to-step correlation of 0.989, a white-noise equivalent of
    0.126 sqrt(1.989 / 0.011) = 1.68, and errors of different photodiodes are uncorrelated (-0.017).
    """

    STATE = ("sigma", "bias", "scale", "P", "omega_prev", "skipped", "rejected", "repairs",
             "css_skipped", "css_rejected", "css_used", "rng", "values")

    def __init__(self, constellation, method="auto", sensors="tam_css", gyro_noise_std=1e-4,
                 bias_rw_std=1e-7, tam_noise_std=300e-9, css_noise_std=0.02, css_model_std=0.03,
                 gate=25.0, init_error_deg=5.0, bias_std0=1e-3, shadow_min=0.05, seed=0,
                 css_measurement="photodiodes", albedo_rel_std=1.0, onboard=None,
                 albedo_scale_std0=0.3, albedo_scale_rw_std=0.012, albedo_model_rel_std=1.68,
                 albedo_iterations=1):
        self._check(method, sensors, css_measurement, seed, gyro_noise_std=gyro_noise_std,
                    tam_noise_std=tam_noise_std, css_noise_std=css_noise_std,
                    css_model_std=css_model_std, bias_rw_std=bias_rw_std, bias_std0=bias_std0,
                    albedo_rel_std=albedo_rel_std, albedo_scale_std0=albedo_scale_std0,
                    albedo_scale_rw_std=albedo_scale_rw_std,
                    albedo_model_rel_std=albedo_model_rel_std)
        method = resolve_method(method, onboard is not None)
        self._albedo_in_model(onboard, method, css_measurement, albedo_scale_std0,
                              albedo_scale_rw_std, albedo_model_rel_std, albedo_iterations)
        self.constellation = constellation
        self.method, self.sensors, self.css_measurement = method, sensors, css_measurement
        self.use_css = sensors in ("tam_css", "css")
        self.use_tam = sensors in ("tam_css", "tam")
        self.gyro_noise_std, self.bias_rw_std = float(gyro_noise_std), float(bias_rw_std)
        self.R_tam = np.eye(3) * tam_noise_std ** 2
        n = constellation.normals_B
        self.R_css = css_noise_std ** 2 * (n.T @ n) + np.eye(3) * css_model_std ** 2
        self.css_var = float(css_noise_std) ** 2
        self.albedo_rel_std = float(albedo_rel_std)
        self.gate = float(gate)
        self.shadow_min = float(shadow_min)
        self.init_error = math.radians(init_error_deg)
        self.bias_std0 = float(bias_std0)
        self.rng = np.random.default_rng(int(seed))
        photodiodes = css_measurement == "photodiodes"
        self.sun_from_css = None
        # the multiplicative EKF keeps the covariance of the body-frame rotation error
        self.multiplicative = method == "mekf"
        if method in ("svd", "svd_ekf"):
            self.sun_from_css = SunFromCurrents(constellation) if photodiodes \
                else SunFromCss(constellation)
        self.sigma = np.zeros(3)
        self.bias = np.zeros(3)
        self.P = np.eye(6 if onboard is None else 7)
        self.omega_prev = None
        self.skipped = self.rejected = self.repairs = 0
        self.css_skipped = self.css_rejected = self.css_used = 0
        # R of the stacked vector measurement (CSS rows first) for each combination of sensors
        self._R = {(True, True): np.block([[self.R_css, np.zeros((3, 3))],
                                          [np.zeros((3, 3)), self.R_tam]]),
                   (True, False): self.R_css, (False, True): self.R_tam}
        self.values = {"sigma_BN_est": [0.0] * 3, "omega_est_B": [0.0] * 3,
                       "gyro_bias_est_B": [0.0] * 3, "P_sigma_diag": [0.0] * 3,
                       "P_bias_diag": [0.0] * 3, "P_sigma_offdiag": [0.0] * 3,
                       "innov_css_B": [0.0] * 3, "innov_tam_B": [0.0] * 3, "innov_sigma": [0.0] * 3,
                       "skipped": [0.0], "rejected": [0.0], "repairs": [0.0],
                       "css_used": [0.0], "css_skipped": [0.0], "css_rejected": [0.0],
                       "albedo_scale_est": [1.0], "P_albedo_scale": [0.0]}

    def _albedo_in_model(self, onboard, method, css_measurement, scale_std0, scale_rw_std,
                         model_rel_std, iterations):
        """The albedo in the measurement model: the onboard model and its scale, a 7th state."""
        if isinstance(iterations, bool) or int(iterations) != iterations or not 1 <= iterations <= 20:
            raise ConfigError(f"albedo_iterations={iterations!r} must be an integer from 1 to 20")
        self.iterations = int(iterations)
        if onboard is not None and (css_measurement != "photodiodes"
                                    or method not in ("ekf", "mekf")):
            raise ConfigError("albedo_in_model needs method='ekf' or 'mekf' and css_measurement="
                              f"'photodiodes' (got method={method!r}, css_measurement="
                              f"{css_measurement!r})")
        self.onboard = onboard
        self.scale_std0 = float(scale_std0)
        self.scale_rw_std = float(scale_rw_std)
        self.model_rel_std = float(model_rel_std)
        self.scale = 1.0
        self.geometry = None

    @staticmethod
    def _check(method, sensors, css_measurement, seed, **positive):
        if method not in METHODS:
            raise ConfigError(f"method={method!r}: choose one of {', '.join(METHODS)}")
        if sensors not in SENSORS:
            raise ConfigError(f"sensors={sensors!r}: choose one of {', '.join(SENSORS)}")
        if css_measurement not in CSS_MEASUREMENTS:
            raise ConfigError(f"css_measurement={css_measurement!r}: choose one of "
                              f"{', '.join(CSS_MEASUREMENTS)}")
        if method in ("svd", "svd_ekf") and sensors != "tam_css":
            raise ConfigError(f"method={method!r} needs two vector sensors: use sensors='tam_css' "
                              "(with one vector sensor only the ekf can estimate the attitude)")
        for name, value in positive.items():
            if not (value >= 0.0 and math.isfinite(value)):
                raise ConfigError(f"{name}={value} must be a finite number >= 0")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ConfigError(f"seed={seed!r} must be an integer >= 0")

    # --- start ----------------------------------------------------------------------------------
    def start(self, sigma_ref, omega_meas):
        """Initial estimate: ``sigma_ref`` turned by init_error about a random axis, bias 0."""
        axis = self.rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        turn = mrp_of_rotation_vector(*(self.init_error * axis))
        self.sigma = np.array(mrp_compose_tuple(tuple(map(float, sigma_ref)), turn))
        self.bias = np.zeros(3)
        # 1 sigma of the MRP (a rotation theta is about 4 sigma); the MEKF's of the angle about
        # each axis: an error of init_error about a random axis is init_error / sqrt(3) per axis
        theta0 = max(self.init_error, math.radians(0.5))
        s_std = theta0 / math.sqrt(3.0) if self.multiplicative else theta0 / 4.0
        self.scale = 1.0
        self.P = np.diag([s_std ** 2] * 3 + [self.bias_std0 ** 2] * 3
                         + ([self.scale_std0 ** 2] if self.onboard is not None else []))
        self.omega_prev = tuple(map(float, omega_meas))
        self._publish(np.zeros(3), np.zeros(3))
        return self.values

    # --- one step -------------------------------------------------------------------------------
    def step(self, dt, omega_meas, y_corr_B, B_meas_B, sHat_N, B_N, shadow, sun_distance,
             albedo_B=(0.0, 0.0, 0.0), currents=None, albedo_currents=None, r_BN_N=None,
             gmst=0.0):
        """Propagate over ``dt`` [s] to the new samples, then update. Returns ``self.values``.

        ``y_corr_B``, ``albedo_B`` [A]: the CSS vector and the albedo vector to subtract from it
        (vector path); ``currents``, ``albedo_currents`` [A] (k,): the photodiode currents and the
        albedo current to remove from each (photodiode path; None: no CSS measurement); with the
        albedo in the model, ``albedo_currents`` is not used and the onboard model needs the
        position ``r_BN_N`` [m] in N and the sidereal angle ``gmst`` [rad]."""
        w = tuple(map(float, omega_meas))
        if not math.isfinite(w[0] + w[1] + w[2]):
            self.skipped += 1              # no rate: hold the estimate, no update
            return self._publish(_ZERO3, _ZERO3)
        move = propagate_multiplicative if self.multiplicative else propagate
        self.sigma, self.P = move(self.sigma, self.bias, self.P, self.omega_prev, w, dt,
                                  self.gyro_noise_std, self.bias_rw_std)
        sigma_before = self.sigma
        if self.onboard is not None:
            self.P[6, 6] += self.scale_rw_std ** 2 * dt
        self.omega_prev = w
        # plain floats: numpy scalars would make every operation below several times slower
        s_N = tuple(map(float, sHat_N))
        B_meas = tuple(map(float, B_meas_B))
        B_ref = tuple(map(float, B_N))
        shadow, sun_distance = float(shadow), float(sun_distance)
        css, css_ok = self._css_input(y_corr_B, albedo_B, currents, albedo_currents, r_BN_N,
                                      gmst, s_N, sun_distance)
        sun_ok = self.use_css and css_ok and math.isfinite(sum(s_N) + shadow + sun_distance) \
            and sun_distance > 0
        tam_ok = self.use_tam and math.isfinite(sum(B_meas) + sum(B_ref))
        if (self.use_css and not sun_ok) or (self.use_tam and not tam_ok):
            self.skipped += 1
        sun_ok = sun_ok and shadow >= self.shadow_min
        factor = flux_factor(shadow, sun_distance) if sun_ok else 0.0
        x = np.concatenate([self.sigma, self.bias] + ([[self.scale]] if self.onboard else []))
        innov_sigma = _ZERO3
        if self.method in ("ekf", "mekf"):
            update = self._ekf_vector if self.css_measurement == "vector" else self._ekf_photodiodes
            if self.onboard is not None:
                update = self._ekf_albedo
            x, innov_css, innov_tam = update(x, css if sun_ok else None, factor, s_N,
                                             B_meas if tam_ok else None, B_ref)
        else:
            x, innov_sigma = self._svd_step(x, css if (sun_ok and tam_ok) else None, factor, s_N,
                                          B_meas, B_ref)
            innov_css = innov_tam = _ZERO3
        self.sigma, self.bias = x[:3], x[3:6]
        if self.onboard is not None:
            self.scale = float(x[6])
        if self.multiplicative:
            # the update's first three states are the rotation error dtheta: turn by it
            turn = (x[:3] - sigma_before).tolist()
            self.sigma = np.array(mrp_compose_tuple(tuple(sigma_before.tolist()),
                                                    mrp_of_rotation_vector(*turn)))
        else:
            self.sigma, self.P = shadow_switch(self.sigma, self.P)
        self.P, repaired = repair_covariance(self.P)
        self.repairs += int(repaired)
        return self._publish(innov_css, innov_tam, innov_sigma)

    def _css_input(self, y_corr_B, albedo_B, currents, albedo_currents, r_BN_N, gmst, s_N,
                   sun_distance):
        """(css, usable): the vector less the albedo vector, or (currents, albedo to remove);
        with the albedo in the model, also the geometry the onboard model needs."""
        if self.css_measurement == "vector":
            yc, ya = tuple(map(float, y_corr_B)), tuple(map(float, albedo_B))
            css = (yc[0] - ya[0], yc[1] - ya[1], yc[2] - ya[2])
            return css, math.isfinite(sum(css))
        css = None
        if currents is not None:
            removed = albedo_currents if albedo_currents is not None else [0.0] * len(currents)
            css = (list(map(float, currents)), list(map(float, removed)))
        ok = css is not None
        if self.onboard is not None:
            r = tuple(map(float, r_BN_N)) if r_BN_N is not None else (math.nan,) * 3
            gmst = float(gmst)
            ok = ok and math.isfinite(sum(r) + gmst) and sum(v * v for v in r) > 0.0
            d = sun_distance
            self.geometry = (r, tuple(r[i] + d * s_N[i] for i in range(3)), gmst)
        return css, ok

    # --- EKF updates ----------------------------------------------------------------------------
    def _ekf_vector(self, x, y, factor, s_N, B_meas, B_ref):
        """The paper's update: the CSS vector (Eq. 25) and the magnetometer, one gated update."""
        innov_css, innov_tam = _ZERO3, _ZERO3
        if y is None and B_meas is None:
            return x, innov_css, innov_tam
        sigma = tuple(map(float, self.sigma))
        G = self._gain(sigma)             # shared by both Jacobians, see rotated_jacobian
        flat, innov = [], []
        if y is not None:
            s_B = mrp_rotate(sigma, s_N)
            h, M = vector_and_jacobian(self.constellation, s_B, factor)
            innov_css = (y[0] - h[0], y[1] - h[1], y[2] - h[2])
            for row in _matmul3(M, _cross_rows(s_B, G)):
                flat += row
            innov += innov_css
        if B_meas is not None:
            innov_tam, rows = self._tam_rows(sigma, G, B_meas, B_ref)
            for row in rows:
                flat += row
            innov += innov_tam
        m = len(innov)
        x, self.P, ok, _ = kalman_update(
            x, self.P, _fromiter(innov, float, m), _fromiter(flat, float, 3 * m).reshape(m, 3),
            self._R[y is not None, B_meas is not None], self.gate)
        self.rejected += 0 if ok else 1
        return x, innov_css, innov_tam

    @staticmethod
    def _tam_rows(sigma, G, B_meas, B_ref):
        b_B = mrp_rotate(sigma, B_ref)
        innov = (B_meas[0] - b_B[0], B_meas[1] - b_B[1], B_meas[2] - b_B[2])
        return innov, _cross_rows(b_B, G)

    def _gated_tam(self, sigma, G, B_meas, B_ref, count=True):
        """(innovation, rows) of the magnetometer if it is measured and passes its gate, else
        None (a refusal counted in ``rejected`` when ``count``)."""
        if B_meas is None:
            return None
        e_tam, H_tam = self._tam_rows(sigma, G, B_meas, B_ref)
        if self._gated(np.array(H_tam), np.array(e_tam), self.R_tam):
            return e_tam, H_tam
        self.rejected += 1 if count else 0
        return None

    def _stacked_R(self, var, m):
        """(m, m) R of the stacked update: the photodiodes' variances ``var`` on the diagonal,
        then the magnetometer's R_tam for the rows after them."""
        n_css = len(var)
        R = np.zeros((m, m))
        R[range(n_css), range(n_css)] = var
        if m > n_css:
            R[n_css:, n_css:] = self.R_tam
        return R

    def _sun_direction_std(self, G, s_N):
        """[rad] 1-sigma uncertainty of the predicted sun direction in B: the attitude covariance
        G P_sigma G^T seen across the sun line, sqrt(trace([s x] P_theta [s x]^T)) (a rotation
        about the sun line, unobservable with the CSS alone, does not move it)."""
        sigma = tuple(map(float, self.sigma))
        S = np.array(_cross_rows(mrp_rotate(sigma, s_N), G))       # d s_B / d sigma
        return math.sqrt(max(0.0, float(np.einsum("ij,jk,ik->", S, self.P[:3, :3], S))))

    def _gated(self, H, e, R):
        """True if the measurement (rows ``H`` on sigma, innovation ``e``, covariance ``R``)
        passes the gate."""
        if self.gate <= 0.0:
            return True
        S = H @ self.P[:3, :3] @ H.T + R
        return float(e @ np.linalg.solve(S, e)) <= self.gate

    def _ekf_photodiodes(self, x, css, factor, s_N, B_meas, B_ref):
        """Per-photodiode update: each lit photodiode a scalar measurement, gated one by one, and
        the magnetometer gated as a whole, then one Kalman update with all that passed."""
        innov_css, innov_tam = _ZERO3, _ZERO3
        sigma = tuple(map(float, self.sigma))
        G = self._gain(sigma)
        rows, innov, var = [], [], []
        self.css_used = 0
        if css is not None:
            e, H, R, used, nan = photodiode_update_rows(
                self.constellation, sigma, G, s_N, factor, css[0], css[1], self.css_var,
                self.albedo_rel_std, 3.0 * self._sun_direction_std(G, s_N))
            self.css_skipped += nan
            if e:
                He = np.array(H)
                S = np.einsum("ij,jk,ik->i", He, self.P[:3, :3], He) + np.array(R)
                ok = (np.array(e) ** 2 <= self.gate * S) if self.gate > 0.0 else np.ones(len(e), bool)
                self.css_rejected += int(len(e) - ok.sum())
                normals = self.constellation.normals_B
                folded = [0.0, 0.0, 0.0]
                for j in np.flatnonzero(ok).tolist():
                    rows.append(H[j])
                    innov.append(e[j])
                    var.append(R[j])
                    n = normals[used[j]]
                    folded = [folded[a] + e[j] * n[a] for a in range(3)]
                innov_css = tuple(folded)
                self.css_used = len(innov)
        tam = self._gated_tam(sigma, G, B_meas, B_ref)
        if tam is not None:
            innov_tam = tam[0]
            rows += tam[1]
            innov += tam[0]
        if not innov:
            return x, innov_css, innov_tam
        R = self._stacked_R(var, len(innov))
        x, self.P, ok, _ = kalman_update(x, self.P, np.array(innov), np.array(rows), R, 0.0)
        self.rejected += 0 if ok else 1
        return x, innov_css, innov_tam

    def _ekf_albedo(self, x, css, factor, s_N, B_meas, B_ref):
        """Per-photodiode update with the albedo in the measurement model (7 states: sigma, bias,
        the onboard albedo's scale): every photodiode the sun or the onboard albedo reaches,
        gated one by one, and the magnetometer. Iterated (``iterations`` > 1, Gauss-Newton on the
        prior): the rows are taken again at the updated estimate until its change is below
        1e-6 rad, dx_i+1 = K_i (z - h(x_i) + H_i dx_i) with the prior's covariance."""
        prior = self.P
        dx = np.zeros(7)
        innov_css = innov_tam = _ZERO3
        for i in range(self.iterations):
            sigma_i = self._iterate_attitude(dx[:3])
            e, H, R, innov_css, innov_tam = self._albedo_measurements(
                sigma_i, self.scale + dx[6], css, factor, s_N, B_meas, B_ref, count=i == 0)
            if e.size == 0:
                return x, innov_css, innov_tam
            new, P, ok, _ = kalman_update(np.zeros(7), prior, e + H @ dx, H, R, 0.0)
            if not ok:
                self.rejected += 1
                return x, innov_css, innov_tam
            step = float(np.abs(new[:3] - dx[:3]).max())
            dx = new
            if step < 1e-6:
                break
        self.P = P
        return x + dx, innov_css, innov_tam

    def _iterate_attitude(self, d):
        """The attitude (3 floats) of the update's iterate ``d``: the prior turned by the rotation
        d (mekf) or moved by the MRP change d (ekf)."""
        prior = tuple(map(float, self.sigma))
        if not d.any():
            return prior
        if self.multiplicative:
            return mrp_compose_tuple(prior, mrp_of_rotation_vector(*d.tolist()))
        return tuple((self.sigma + d).tolist())

    def _albedo_measurements(self, sigma, scale, css, factor, s_N, B_meas, B_ref, count=True):
        """(innovations (m,), rows (m, 7), R (m, m), innov_css, innov_tam) at the attitude
        ``sigma`` and onboard scale ``scale``: the photodiodes that pass their gate, then the
        magnetometer if it passes its own (both gates with the prior's covariance); the counters
        of skipped and refused samples are kept with ``count`` (the first iteration)."""
        G = self._gain(sigma)
        blocks, innov, var = [], [], []
        innov_css, innov_tam = _ZERO3, _ZERO3
        self.css_used = 0
        if css is not None:
            r_N, r_S, gmst = self.geometry
            I_alb, W = self.onboard.currents(np.array(sigma), r_N, r_S, gmst)
            model_var = (self.model_rel_std * scale * I_alb) ** 2
            e, rows, R, used, nan = photodiode_albedo_rows(
                self.constellation, sigma, G, s_N, factor, css[0], I_alb, W, scale,
                math.sqrt(self.css_var), model_var, 3.0 * self._sun_direction_std(G, s_N))
            self.css_skipped += nan if count else 0
            if e.size:
                H = np.zeros((e.size, 7))
                H[:, :3], H[:, 6] = rows[:, :3], rows[:, 3]
                S = np.einsum("ij,jk,ik->i", H, self.P, H) + R
                ok = (e * e <= self.gate * S) if self.gate > 0.0 else np.ones(e.size, bool)
                self.css_rejected += int(e.size - ok.sum()) if count else 0
                blocks.append(H[ok])
                innov += e[ok].tolist()
                var += R[ok].tolist()
                innov_css = tuple((e[ok] @ self.constellation.normals_B[used[ok]]).tolist())
                self.css_used = int(ok.sum())
        tam = self._gated_tam(sigma, G, B_meas, B_ref, count)
        if tam is not None:
            innov_tam = tam[0]
            H = np.zeros((3, 7))
            H[:, :3] = tam[1]
            blocks.append(H)
            innov += tam[0]
        H = np.vstack(blocks) if blocks else np.zeros((0, 7))
        return np.array(innov), H, self._stacked_R(var, len(innov)), innov_css, innov_tam

    # --- single frame ---------------------------------------------------------------------------
    def _sun_direction(self, css, factor):
        """(s_B (3,), information (3, 3) on the rotation error) from the CSS, or None."""
        if self.css_measurement == "vector":
            s_B = self.sun_from_css(np.array(css), factor)
            if s_B is None:
                return None
            a = self.sun_from_css.angular_std(s_B, math.sqrt(self.R_css[0, 0])) ** -2
            return s_B, (a * (np.eye(3) - np.outer(s_B, s_B))).tolist()
        currents, removed = css
        z, w = [], []
        for current, alb in zip(currents, removed):
            ok = current == current and alb == alb
            if not ok:
                self.css_skipped += 1
            z.append(current - alb if ok else 0.0)
            w.append(1.0 / (self.css_var + (self.albedo_rel_std * alb) ** 2) if ok else 0.0)
        fit = self.sun_from_css(z, w, factor)
        if fit is None:
            return None
        s_B, tangents, P_t = fit
        return s_B, sun_information(s_B, tangents, P_t)

    def _svd(self, css, factor, B_meas, B_N, sHat_N):
        """(sigma (3,), P_theta (3, 3) [rad^2]) of Wahba's problem for the magnetometer and the
        sun direction, or None (3-float inputs). The SVD weighs each direction by its inverse
        variance (the sun's: the mean of its two tangent variances); P_theta adds their full
        information."""
        nb = math.sqrt(B_meas[0] ** 2 + B_meas[1] ** 2 + B_meas[2] ** 2)
        nr = math.sqrt(B_N[0] ** 2 + B_N[1] ** 2 + B_N[2] ** 2)
        if not (nb > 0.0 and nr > 0.0):
            return None                   # no field yet (an importer's start values)
        sun = self._sun_direction(css, factor)
        if sun is None:
            return None
        s_B, info = sun
        b = (B_meas[0] / nb, B_meas[1] / nb, B_meas[2] / nb)
        a_tam = nr * nr / self.R_tam[0, 0]
        a_css = 0.5 * (info[0][0] + info[1][1] + info[2][2])
        C, _ = wahba_svd([b, s_B], [(B_N[0] / nr, B_N[1] / nr, B_N[2] / nr), sHat_N],
                         [a_tam, a_css])
        for i in range(3):              # + a_tam (I - b b^T), the field direction's information
            for j in range(3):
                info[i][j] += a_tam * ((1.0 if i == j else 0.0) - b[i] * b[j])
        return quat_to_mrp(dcm_to_quat(C)), _inverse_sym3(info)

    def _svd_step(self, x, css, factor, s_N, B_meas, B_ref):
        innov_css = _ZERO3
        solution = None
        if css is not None:
            solution = self._svd(css, factor, B_meas, B_ref, s_N)
        if solution is None:
            return x, innov_css           # no solution (eclipse, bad data): keep the prediction
        if self.method == "svd":
            self.sigma = solution[0]
            return np.concatenate([self.sigma, self.bias]), innov_css
        z = solution[0]
        shadow_z = -z / (z @ z)
        if np.linalg.norm(shadow_z - self.sigma) < np.linalg.norm(z - self.sigma):
            z = shadow_z
        Bs = mrp_kinematics(self.sigma)
        R = Bs @ solution[1] @ Bs.T / 16.0
        innov = z - self.sigma
        x, self.P, ok, _ = kalman_update(x, self.P, innov, _H_ATTITUDE, R, self.gate)
        self.rejected += 0 if ok else 1
        return x, innov

    def _gain(self, sigma):
        """The Jacobian rows' right factor: G = d theta / d sigma on MRPs, the identity on the
        multiplicative EKF's rotation error."""
        return _IDENTITY3 if self.multiplicative else _rotation_gain(*sigma)

    def mrp_covariance(self):
        """(3, 3) covariance of the MRP: P[:3, :3], or from the rotation error's (mekf)
        B P_theta B^T / 16."""
        if not self.multiplicative:
            return self.P[:3, :3]
        B = mrp_kinematics(self.sigma)
        return B @ self.P[:3, :3] @ B.T / 16.0

    def _publish(self, innov_css, innov_tam, innov_sigma=_ZERO3):
        out = self.values
        out["sigma_BN_est"] = self.sigma.tolist()
        w = self.omega_prev if self.omega_prev is not None else _ZERO3
        b = self.bias.tolist()
        out["omega_est_B"] = [float(w[0]) - b[0], float(w[1]) - b[1], float(w[2]) - b[2]]
        out["gyro_bias_est_B"] = b
        diag = self.P.diagonal().tolist()
        P = self.mrp_covariance()
        out["P_sigma_diag"] = [float(P[0, 0]), float(P[1, 1]), float(P[2, 2])]
        out["P_bias_diag"] = diag[3:6]
        out["P_sigma_offdiag"] = [float(P[0, 1]), float(P[0, 2]), float(P[1, 2])]
        out["innov_css_B"] = list(map(float, innov_css))
        out["innov_tam_B"] = list(map(float, innov_tam))
        out["innov_sigma"] = list(map(float, innov_sigma))
        out["skipped"] = [float(self.skipped)]
        out["rejected"] = [float(self.rejected)]
        out["repairs"] = [float(self.repairs)]
        out["css_used"] = [float(self.css_used)]
        out["css_skipped"] = [float(self.css_skipped)]
        out["css_rejected"] = [float(self.css_rejected)]
        if self.onboard is not None:
            out["albedo_scale_est"] = [self.scale]
            out["P_albedo_scale"] = [float(self.P[6, 6])]
        return out


__all__ = ["AttitudeFilterCore", "CSS_MEASUREMENTS", "METHODS", "SENSORS", "resolve_method",
           "photodiode_update_rows", "sun_information", "attitude_error", "css_measurement",
           "kalman_update", "kinematics_jacobian", "propagate", "repair_covariance",
           "rotated_jacobian", "shadow_switch", "wahba_svd"]
