"""The single-frame attitude: Wahba's problem (paper Eq. 21) for the magnetometer's field direction
and the CSS sun direction, solved by SVD, with the covariance of its error.

The sun direction comes from the weighted least-squares fit of the photodiode currents
(:class:`fmus.estimators.css_model.SunFromCurrents`) or from the inversion of the summed vector's
model (:class:`fmus.estimators.css_model.SunFromCss`). Each direction's information on the
body-frame rotation error: a_j (I - b_j b_j^T) for an isotropic direction error (the TAM), the
full tangent information for the sun (:func:`sun_information`); the solution's covariance is the
inverse of their sum. The SVD weighs each direction by its inverse variance (the sun's: the mean
of its two tangent variances).
"""

import math

import numpy as np

from ..common.attitude import dcm_to_quat, quat_to_mrp
from .css_model import SunFromCss, SunFromCurrents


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
    return U @ Vt, inverse_sym3(info.tolist())


def _det3(m):
    (a, b, c), (d, e, f), (g, h, i) = m
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def inverse_sym3(m):
    """(3, 3) inverse of a symmetric 3x3 given as nested lists (adjugate over determinant)."""
    (a, b, c), (_, e, f), (_, _, i) = m
    A, B, C = e * i - f * f, c * f - b * i, b * f - c * e
    det = a * A + b * B + c * C
    if det == 0.0:
        raise np.linalg.LinAlgError("singular information matrix (parallel vectors)")
    D, E, F = a * i - c * c, b * c - a * f, a * e - b * b
    return np.array([[A, B, C], [B, D, E], [C, E, F]]) / det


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


class SingleFrame:
    """The SVD attitude of one sample. ``SingleFrame(constellation, css_measurement, css_var,
    albedo_rel_std, R_css, tam_var)``: the photodiode noise variance [A^2] and the removed
    albedo's relative uncertainty weigh each current (photodiode path); ``R_css`` (3, 3) [A^2] is
    the vector's noise (vector path); ``tam_var`` [T^2] the magnetometer's per axis.

    ``solve(sample)`` -> (sigma (3,), P_theta (3, 3) [rad^2]) or None (no sun, no field, a
    degenerate fit); a NaN current or albedo leaves that photodiode out of the fit.
    """

    def __init__(self, constellation, css_measurement, css_var, albedo_rel_std, R_css, tam_var):
        self.vector = css_measurement == "vector"
        self.sun_fit = SunFromCss(constellation) if self.vector else SunFromCurrents(constellation)
        self.css_var = float(css_var)
        self.albedo_rel_std = float(albedo_rel_std)
        self.vector_std = math.sqrt(float(R_css[0, 0]))
        self.tam_var = float(tam_var)

    def sun_direction(self, sample):
        """(s_B (3 floats), information (3, 3) nested list on the rotation error) or None."""
        if self.vector:
            s_B = self.sun_fit(np.array(sample.vector), sample.factor)
            if s_B is None:
                return None
            a = self.sun_fit.angular_std(s_B, self.vector_std) ** -2
            return s_B, (a * (np.eye(3) - np.outer(s_B, s_B))).tolist()
        z, w = [], []
        var = sample.removed_var.tolist() if sample.removed_var is not None else None
        for i, (current, alb) in enumerate(zip(sample.currents.tolist(),
                                               sample.removed.tolist())):
            ok = current == current and alb == alb
            extra = (self.albedo_rel_std * alb) ** 2 if var is None else var[i]
            z.append(current - alb if ok else 0.0)
            w.append(1.0 / (self.css_var + extra) if ok else 0.0)
        fit = self.sun_fit(z, w, sample.factor)
        if fit is None:
            return None
        s_B, tangents, P_t = fit
        return s_B, sun_information(s_B, tangents, P_t)

    def solve(self, sample):
        B_meas, B_N = sample.B_meas, sample.B_ref
        if B_meas is None or not sample.factor > 0.0:
            return None
        nb = math.sqrt(B_meas[0] ** 2 + B_meas[1] ** 2 + B_meas[2] ** 2)
        nr = math.sqrt(B_N[0] ** 2 + B_N[1] ** 2 + B_N[2] ** 2)
        if not (nb > 0.0 and nr > 0.0):
            return None                   # no field yet (an importer's start values)
        sun = self.sun_direction(sample)
        if sun is None:
            return None
        s_B, info = sun
        b = (B_meas[0] / nb, B_meas[1] / nb, B_meas[2] / nb)
        a_tam = nr * nr / self.tam_var
        a_css = 0.5 * (info[0][0] + info[1][1] + info[2][2])
        C, _ = wahba_svd([b, s_B], [(B_N[0] / nr, B_N[1] / nr, B_N[2] / nr), sample.s_N],
                         [a_tam, a_css])
        for i in range(3):              # + a_tam (I - b b^T), the field direction's information
            for j in range(3):
                info[i][j] += a_tam * ((1.0 if i == j else 0.0) - b[i] * b[j])
        return quat_to_mrp(dcm_to_quat(C)), inverse_sym3(info)
