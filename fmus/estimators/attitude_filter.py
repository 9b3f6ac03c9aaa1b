"""Attitude filters (paper Sec. III): EKF on MRPs with gyro bias, SVD (Wahba), SVD-aided EKF.

State x = (sigma_BN, b): the MRP of B relative to N and the gyro bias [rad/s]. The kinematics are
driven by the gyro (omega = omega_meas - b, linear between two samples); the bias is a random walk.

Measurements:
- CSS, as the corrected CSS vector y_corr against the constellation's model of it,
  h(sigma) = k M(s_B) s_B with s_B = [BN(sigma)] sHat_N (:mod:`fmus.estimators.css_model`). A
  normalised y is not the sun direction (about 6.5 deg off on average for the paper's layout).
- TAM: h(sigma) = [BN(sigma)] B_N.
Both Jacobians use d([BN] v)/d sigma = [w x] 4 B(sigma)^T / (1 + |sigma|^2)^2 with w = [BN] v.

The MRP switches to its shadow set when |sigma| > 1; the covariance follows with
J = d sigma_s / d sigma = (2 sigma sigma^T - |sigma|^2 I) / |sigma|^4 (Karlgaard & Schaub 2009).

SVD solves Wahba's problem (Eq. 21) for the TAM field direction and the CSS sun direction (the
sun unit vector recovered by inverting the constellation model); its error covariance is
(sum_j a_j (I - b_j b_j^T))^-1 in B, a_j the inverse variances. The SVD-aided EKF uses that
solution as a direct MRP measurement, H = [I 0], R = 1/16 B P_theta B^T (Eq. 22-24).

Functions are free and pure so that the tests can check them one by one against independent
derivations; :class:`AttitudeFilterCore` strings them together.
"""

import math

import numpy as np
from scipy.linalg.lapack import dposv as _dposv, dpotrf as _dpotrf

from ..common.attitude import (dcm_to_quat, mrp_compose_tuple, mrp_kinematics,
                               mrp_of_rotation_vector, mrp_rate, mrp_rotate, mrp_to_dcm,
                               quat_to_mrp)
from ..common.errors import ConfigError
from ..common.state import Stateful
from .css_model import SunFromCss, flux_factor, vector_and_jacobian

METHODS = ("ekf", "svd", "svd_ekf")
SENSORS = ("tam_css", "css")


# --- kinematics and Jacobians -----------------------------------------------------------------
def _b_matrix(s1, s2, s3):
    """[B(sigma)] of the MRP kinematics from scalars (as fmus.common.attitude.mrp_kinematics)."""
    ss = s1 * s1 + s2 * s2 + s3 * s3
    c = 1.0 - ss
    return np.array([[c + 2 * s1 * s1, 2 * (s1 * s2 - s3), 2 * (s1 * s3 + s2)],
                     [2 * (s2 * s1 + s3), c + 2 * s2 * s2, 2 * (s2 * s3 - s1)],
                     [2 * (s3 * s1 - s2), 2 * (s3 * s2 + s1), c + 2 * s3 * s3]])


def _tilde(w1, w2, w3):
    return np.array([[0.0, -w3, w2], [w3, 0.0, -w1], [-w2, w1, 0.0]])


def _rotation_gain(s1, s2, s3):
    """G = 4 B(sigma)^T / (1 + |sigma|^2)^2: a change d sigma turns B by the angle G d sigma."""
    ss = s1 * s1 + s2 * s2 + s3 * s3
    return _b_matrix(s1, s2, s3).T * (4.0 / (1.0 + ss) ** 2)


def rotated_jacobian(sigma, v_N):
    """(3, 3) d([BN(sigma)] v_N)/d sigma = [w x] G with w = [BN] v_N."""
    s1, s2, s3 = (float(v) for v in sigma)
    w = mrp_rotate((s1, s2, s3), tuple(float(v) for v in v_N))
    return _tilde(*w) @ _rotation_gain(s1, s2, s3)


def kinematics_jacobian(sigma, omega):
    """(3, 3) d sigma_dot / d sigma of sigma_dot = 1/4 B(sigma) omega."""
    s = np.asarray(sigma, dtype=float)
    w = np.asarray(omega, dtype=float)
    return 0.5 * (np.outer(s, w) - np.outer(w, s) - _tilde(*w) + (s @ w) * np.eye(3))


def shadow_switch(sigma, P):
    """(sigma, P) after switching to the shadow set when |sigma| > 1, else unchanged."""
    s = np.asarray(sigma, dtype=float)
    ss = s @ s
    if ss <= 1.0:
        return s, P
    J = (2.0 * np.outer(s, s) - ss * np.eye(3)) / (ss * ss)
    P = P.copy()
    P[:3, :3] = J @ P[:3, :3] @ J.T
    P[:3, 3:] = J @ P[:3, 3:]
    P[3:, :3] = P[:3, 3:].T
    return -s / ss, P


def propagate(sigma, bias, P, omega_start, omega_end, dt, gyro_noise_std, bias_rw_std):
    """Propagate the state and covariance over ``dt`` [s] with the gyro samples at both ends.

    The rate omega(t) - bias is linear between the samples; the MRP is integrated with RK4 and the
    covariance with Phi = exp(A dt) (second order) and Q from the gyro noise (an angle error of
    gyro_noise_std dt per step; 1/16 B B^T = (1 + s^2)^2 / 16 I) and the bias random walk
    (bias_rw_std^2 dt).
    """
    b1, b2, b3 = (float(v) for v in bias)
    o0 = [float(v) for v in omega_start]
    o1 = [float(v) for v in omega_end]
    w0 = (o0[0] - b1, o0[1] - b2, o0[2] - b3)
    w1 = (o1[0] - b1, o1[1] - b2, o1[2] - b3)
    wm = (0.5 * (w0[0] + w1[0]), 0.5 * (w0[1] + w1[1]), 0.5 * (w0[2] + w1[2]))
    s = tuple(float(v) for v in sigma)
    half = 0.5 * dt
    k1 = mrp_rate(s, w0)
    k2 = mrp_rate(tuple(s[i] + half * k1[i] for i in range(3)), wm)
    k3 = mrp_rate(tuple(s[i] + half * k2[i] for i in range(3)), wm)
    k4 = mrp_rate(tuple(s[i] + dt * k3[i] for i in range(3)), w1)
    s_new = np.array([s[i] + dt / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(3)])
    s1, s2, s3 = s
    m1, m2, m3 = wm
    sw = s1 * m1 + s2 * m2 + s3 * m3
    ss = s1 * s1 + s2 * s2 + s3 * s3
    c = 1.0 - ss
    h, q = 0.5 * dt, -0.25 * dt
    # A dt with d sigma_dot / d sigma = 1/2 (s w^T - w s^T - [w x] + (s . w) I) and
    # d sigma_dot / d bias = -1/4 B(sigma)
    Ad = _array([
        [h * sw, h * (s1 * m2 - m1 * s2 + m3), h * (s1 * m3 - m1 * s3 - m2),
         q * (c + 2 * s1 * s1), q * 2 * (s1 * s2 - s3), q * 2 * (s1 * s3 + s2)],
        [h * (s2 * m1 - m2 * s1 - m3), h * sw, h * (s2 * m3 - m2 * s3 + m1),
         q * 2 * (s2 * s1 + s3), q * (c + 2 * s2 * s2), q * 2 * (s2 * s3 - s1)],
        [h * (s3 * m1 - m3 * s1 + m2), h * (s3 * m2 - m3 * s2 - m1), h * sw,
         q * 2 * (s3 * s1 - s2), q * 2 * (s3 * s2 + s1), q * (c + 2 * s3 * s3)],
        [0.0] * 6, [0.0] * 6, [0.0] * 6])
    Phi = _EYE6 + Ad + 0.5 * (Ad @ Ad)
    P_new = Phi @ P @ Phi.T
    q_att = (gyro_noise_std * dt * (1.0 + ss) / 4.0) ** 2
    P_new.flat[_DIAG_ATT] += q_att
    P_new.flat[_DIAG_BIAS] += bias_rw_std ** 2 * dt
    s_new, P_new = shadow_switch(s_new, P_new)
    return s_new, P_new


_EYE6 = np.eye(6)
_DIAG_ATT = np.array([0, 7, 14])            # flat indices of P[0,0], P[1,1], P[2,2]
_DIAG_BIAS = np.array([21, 28, 35])
_array = np.array



def kalman_update(x, P, innovation, H, R, gate=0.0):
    """Kalman update P = (I - K H) P, symmetrised (the covariance is checked for positive
    definiteness after every step, see repair_covariance). Returns (x, P, accepted, d2) with d2
    the squared Mahalanobis distance; with ``gate`` > 0 an update whose d2 exceeds it is refused
    (x, P returned unchanged). S is solved by its Cholesky factor (one LAPACK call)."""
    PHt = P @ H.T
    S = H @ PHt + R
    rhs = np.empty((S.shape[0], PHt.shape[0] + 1))
    rhs[:, :-1] = PHt.T
    rhs[:, -1] = innovation
    _, solved, info = _dposv(S, rhs)
    if info != 0:
        return x, P, False, math.inf
    d2 = float(innovation @ solved[:, -1])
    if gate > 0.0 and d2 > gate:
        return x, P, False, d2
    K = solved[:, :-1].T                         # (S^-1 H P)^T = P H^T S^-1
    x = x + K @ innovation
    P = P - K @ PHt.T                            # (I - K H) P, kept symmetric below
    return x, 0.5 * (P + P.T), True, d2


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
    of the small body-frame rotation error of the solution."""
    b = np.asarray(b_vectors, dtype=float)
    r = np.asarray(r_vectors, dtype=float)
    a = np.asarray(weights, dtype=float)
    Bm = (b * a[:, None]).T @ r
    U, _, Vt = np.linalg.svd(Bm)
    d = np.linalg.det(U) * np.linalg.det(Vt)
    C = U @ np.diag([1.0, 1.0, d]) @ Vt
    info = sum(a_j * (np.eye(3) - np.outer(b_j, b_j)) for a_j, b_j in zip(a, b))
    return C, np.linalg.inv(info)


def attitude_error(sigma_est, sigma_true):
    """(angle [rad], rotation vector (3,) [rad] in B) of the estimate relative to the truth."""
    d = mrp_to_dcm(sigma_est) @ mrp_to_dcm(sigma_true).T
    q = dcm_to_quat(d)
    angle = 2.0 * math.atan2(float(np.linalg.norm(q[:3])), float(q[3]))
    vec = q[:3] * (angle / max(1e-300, math.sin(angle / 2.0))) if angle > 1e-12 else 2.0 * q[:3]
    return angle, vec


class AttitudeFilterCore(Stateful):
    """One attitude estimator. Keywords (defaults in parentheses):

    ``method`` ekf | svd | svd_ekf; ``sensors`` tam_css | css; ``constellation``;
    ``gyro_noise_std`` [rad/s] (1e-4); ``bias_rw_std`` [rad/s/sqrt(s)] (1e-7); ``tam_noise_std``
    [T] (300e-9); ``css_noise_std`` [A] (0.02) per photodiode; ``css_model_std`` [A] (0.03) per
    component of the vector for what the albedo correction leaves; ``gate`` (25, the squared
    Mahalanobis distance beyond which an update is refused; 0 = off); ``init_error_deg`` (5) and
    ``seed``: the initial estimate is the reference attitude turned by this angle about a seeded
    random axis; ``bias_std0`` [rad/s] (1e-3) initial bias uncertainty; ``shadow_min`` (0.05) no
    sun update below this visible sun fraction.
    """

    STATE = ("sigma", "bias", "P", "omega_prev", "skipped", "rejected", "repairs", "rng", "values")

    def __init__(self, constellation, method="ekf", sensors="tam_css", gyro_noise_std=1e-4,
                 bias_rw_std=1e-7, tam_noise_std=300e-9, css_noise_std=0.02, css_model_std=0.03,
                 gate=25.0, init_error_deg=5.0, bias_std0=1e-3, shadow_min=0.05, seed=0):
        if method not in METHODS:
            raise ConfigError(f"method={method!r}: choose one of {', '.join(METHODS)}")
        if sensors not in SENSORS:
            raise ConfigError(f"sensors={sensors!r}: choose one of {', '.join(SENSORS)}")
        if method != "ekf" and sensors != "tam_css":
            raise ConfigError(f"method={method!r} needs two vector sensors: use sensors='tam_css' "
                              "(with CSS alone only the ekf can estimate the attitude)")
        for name, value in (("gyro_noise_std", gyro_noise_std), ("tam_noise_std", tam_noise_std),
                            ("css_noise_std", css_noise_std), ("css_model_std", css_model_std),
                            ("bias_rw_std", bias_rw_std), ("bias_std0", bias_std0)):
            if not (value >= 0.0 and math.isfinite(value)):
                raise ConfigError(f"{name}={value} must be a finite number >= 0")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ConfigError(f"seed={seed!r} must be an integer >= 0")
        self.constellation = constellation
        self.method, self.sensors = method, sensors
        self.gyro_noise_std, self.bias_rw_std = float(gyro_noise_std), float(bias_rw_std)
        self.R_tam = np.eye(3) * tam_noise_std ** 2
        n = constellation.normals_B
        self.R_css = css_noise_std ** 2 * (n.T @ n) + np.eye(3) * css_model_std ** 2
        self.gate = float(gate)
        self.shadow_min = float(shadow_min)
        self.init_error = math.radians(init_error_deg)
        self.bias_std0 = float(bias_std0)
        self.rng = np.random.default_rng(int(seed))
        self.sun_from_css = SunFromCss(constellation) if method != "ekf" else None
        self.sigma = np.zeros(3)
        self.bias = np.zeros(3)
        self.P = np.eye(6)
        self.omega_prev = None
        self.skipped = self.rejected = self.repairs = 0
        self.values = {"sigma_BN_est": [0.0] * 3, "omega_est_B": [0.0] * 3,
                       "gyro_bias_est_B": [0.0] * 3, "P_sigma_diag": [0.0] * 3,
                       "P_bias_diag": [0.0] * 3,
                       "innov_css_B": [0.0] * 3, "innov_tam_B": [0.0] * 3,
                       "skipped": [0.0], "rejected": [0.0], "repairs": [0.0]}

    # --- start ----------------------------------------------------------------------------------
    def start(self, sigma_ref, omega_meas):
        """Initial estimate: ``sigma_ref`` turned by init_error about a random axis, bias 0."""
        axis = self.rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        turn = mrp_of_rotation_vector(*(self.init_error * axis))
        self.sigma = np.array(mrp_compose_tuple(tuple(map(float, sigma_ref)), turn))
        self.bias = np.zeros(3)
        s_std = max(self.init_error, math.radians(0.5)) / 4.0
        self.P = np.diag([s_std ** 2] * 3 + [self.bias_std0 ** 2] * 3)
        self.omega_prev = np.asarray(omega_meas, dtype=float)
        self._publish(np.zeros(3), np.zeros(3))
        return self.values

    # --- measurements ---------------------------------------------------------------------------
    def _css_model(self, sigma, sHat_N, factor, G):
        s_B = mrp_rotate(sigma, sHat_N)
        h, M = vector_and_jacobian(self.constellation, np.array(s_B), factor)
        return h, M @ (_tilde(*s_B) @ G)

    def _tam_model(self, sigma, B_N, G):
        b_B = mrp_rotate(sigma, B_N)
        return np.array(b_B), _tilde(*b_B) @ G

    def _svd(self, y, factor, B_meas, B_N, sHat_N):
        s_B = self.sun_from_css(y, factor)
        if s_B is None:
            return None
        b_tam = B_meas / np.linalg.norm(B_meas)
        r_tam = B_N / np.linalg.norm(B_N)
        # weights: inverse angular variances of the two directions
        a_tam = (np.linalg.norm(B_N) / math.sqrt(self.R_tam[0, 0])) ** 2
        a_css = self.sun_from_css.angular_std(s_B, math.sqrt(self.R_css[0, 0])) ** -2
        C, P_theta = wahba_svd([b_tam, s_B], [r_tam, sHat_N], [a_tam, a_css])
        return quat_to_mrp(dcm_to_quat(C)), P_theta

    # --- one step -------------------------------------------------------------------------------
    def step(self, dt, omega_meas, y_corr_B, B_meas_B, sHat_N, B_N, shadow, sun_distance,
             albedo_B=(0.0, 0.0, 0.0)):
        """Propagate over ``dt`` [s] to the new samples, then update. Returns ``self.values``."""
        w = np.asarray(omega_meas, dtype=float)
        if not math.isfinite(w[0] + w[1] + w[2]):
            self.skipped += 1              # no rate: hold the estimate, no update
            return self._publish(np.zeros(3), np.zeros(3))
        self.sigma, self.P = propagate(self.sigma, self.bias, self.P, self.omega_prev, w, dt,
                                       self.gyro_noise_std, self.bias_rw_std)
        self.omega_prev = w
        y = np.asarray(y_corr_B, dtype=float) - np.asarray(albedo_B, dtype=float)
        s_N = np.asarray(sHat_N, dtype=float)
        B_meas = np.asarray(B_meas_B, dtype=float)
        B_ref = np.asarray(B_N, dtype=float)
        sun_ok = (math.isfinite(float(y.sum() + s_N.sum()) + shadow + sun_distance)
                  and sun_distance > 0)
        tam_ok = self.sensors == "tam_css" and math.isfinite(float(B_meas.sum() + B_ref.sum()))
        if not sun_ok or (self.sensors == "tam_css" and not tam_ok):
            self.skipped += 1
        sun_ok = sun_ok and shadow >= self.shadow_min
        factor = flux_factor(shadow, sun_distance) if sun_ok else 0.0
        innov_css, innov_tam = np.zeros(3), np.zeros(3)
        x = np.concatenate([self.sigma, self.bias])
        if self.method in ("svd", "svd_ekf"):
            solution = self._svd(y, factor, B_meas, B_ref, s_N) if (sun_ok and tam_ok) else None
            if solution is None:
                pass                       # no solution (eclipse, bad data): keep the prediction
            elif self.method == "svd":
                self.sigma = solution[0]
                x = np.concatenate([self.sigma, self.bias])
            else:
                z = solution[0]
                shadow_z = -z / (z @ z)
                if np.linalg.norm(shadow_z - self.sigma) < np.linalg.norm(z - self.sigma):
                    z = shadow_z
                H = np.hstack([np.eye(3), np.zeros((3, 3))])
                Bs = mrp_kinematics(self.sigma)
                R = Bs @ solution[1] @ Bs.T / 16.0
                innov = z - self.sigma
                x, self.P, ok, _ = kalman_update(x, self.P, innov, H, R, self.gate)
                self.rejected += 0 if ok else 1
                innov_css = innov
        else:
            rows = 3 * (int(sun_ok) + int(tam_ok))
            if rows:
                H = np.zeros((rows, 6))
                R = np.zeros((rows, rows))
                innov = np.empty(rows)
                i = 0
                sigma = tuple(float(v) for v in self.sigma)
                G = _rotation_gain(*sigma)    # shared by both Jacobians, see rotated_jacobian
                if sun_ok:
                    h, H[0:3, :3] = self._css_model(sigma, s_N, factor, G)
                    innov[0:3] = y - h
                    R[0:3, 0:3] = self.R_css
                    i = 3
                if tam_ok:
                    h, H[i:i + 3, :3] = self._tam_model(sigma, B_ref, G)
                    innov[i:i + 3] = B_meas - h
                    R[i:i + 3, i:i + 3] = self.R_tam
                x, self.P, ok, _ = kalman_update(x, self.P, innov, H, R, self.gate)
                self.rejected += 0 if ok else 1
                if sun_ok:
                    innov_css = innov[:3]
                if tam_ok:
                    innov_tam = innov[-3:]
        self.sigma, self.bias = x[:3], x[3:]
        self.sigma, self.P = shadow_switch(self.sigma, self.P)
        self.P, repaired = repair_covariance(self.P)
        self.repairs += int(repaired)
        return self._publish(innov_css, innov_tam)

    def _publish(self, innov_css, innov_tam):
        out = self.values
        out["sigma_BN_est"] = self.sigma.tolist()
        w = self.omega_prev if self.omega_prev is not None else np.zeros(3)
        out["omega_est_B"] = (w - self.bias).tolist()
        out["gyro_bias_est_B"] = self.bias.tolist()
        diag = np.diag(self.P).tolist()
        out["P_sigma_diag"], out["P_bias_diag"] = diag[:3], diag[3:]
        out["innov_css_B"] = list(map(float, innov_css))
        out["innov_tam_B"] = list(map(float, innov_tam))
        out["skipped"] = [float(self.skipped)]
        out["rejected"] = [float(self.rejected)]
        out["repairs"] = [float(self.repairs)]
        return out


__all__ = ["AttitudeFilterCore", "METHODS", "SENSORS", "attitude_error", "kalman_update",
           "kinematics_jacobian", "propagate", "repair_covariance", "rotated_jacobian",
           "shadow_switch", "wahba_svd"]
