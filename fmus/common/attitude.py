"""Attitude math: modified Rodrigues parameters (MRP), direction cosine matrices, quaternions.

Conventions (Schaub & Junkins, *Analytical Mechanics of Space Systems*, 2nd ed., ch. 3):

- ``sigma_BN`` = tan(Phi/4) e: the MRP of frame B relative to N (principal axis e, angle Phi).
- ``dcm_BN`` maps N components to B components: ``v_B = dcm_BN @ v_N``.
- ``q_BN`` = (x, y, z, w), scalar last (the Foxglove / scipy order), with w = cos(Phi/2) and
  (x, y, z) = e sin(Phi/2). As an active rotation it turns N's axes into B's, which is the rotation
  of a ``foxglove.FrameTransform`` with parent N and child B.
- The shadow set of sigma is -sigma/|sigma|^2; the switch to it happens when |sigma| > 1, so that
  |sigma| <= 1 always (Phi <= 180 deg).

All functions take and return numpy arrays of shape (3,), (4,) or (3, 3) as documented.
"""

import math

import numpy as np


def tilde(v):
    """(3, 3) cross-product matrix of a (3,) vector: ``tilde(a) @ b == np.cross(a, b)``."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def mrp_to_dcm(sigma):
    """[-] (3, 3) DCM [BN] of the (3,) MRP ``sigma`` (Schaub & Junkins Eq. 3.154)."""
    s = np.asarray(sigma, dtype=float)
    s2 = s @ s
    st = tilde(s)
    return np.eye(3) + (8.0 * st @ st - 4.0 * (1.0 - s2) * st) / (1.0 + s2) ** 2


def mrp_to_quat(sigma):
    """(4,) quaternion (x, y, z, w), w >= 0, of the (3,) MRP ``sigma``."""
    s = np.asarray(sigma, dtype=float)
    s2 = s @ s
    q = np.empty(4)
    q[:3] = 2.0 * s / (1.0 + s2)
    q[3] = (1.0 - s2) / (1.0 + s2)
    return q if q[3] >= 0.0 else -q


def quat_to_mrp(q):
    """(3,) MRP with |sigma| <= 1 of the (4,) quaternion ``q`` = (x, y, z, w), any norm > 0."""
    q = np.asarray(q, dtype=float)
    norm = math.sqrt(q @ q)
    if norm == 0.0:
        raise ValueError("quaternion has zero norm")
    q = q / norm
    if q[3] < 0.0:
        q = -q
    return q[:3] / (1.0 + q[3])


def dcm_to_quat(dcm):
    """(4,) quaternion (x, y, z, w), w >= 0, of the (3, 3) DCM [BN] (Shepperd's method)."""
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = np.asarray(dcm, dtype=float).tolist()
    tr = c00 + c11 + c22
    # the largest of the four squared components gives the best-conditioned square root
    b2 = ((1 + 2 * c00 - tr) / 4, (1 + 2 * c11 - tr) / 4, (1 + 2 * c22 - tr) / 4, (1 + tr) / 4)
    i = max(range(4), key=b2.__getitem__)
    if i == 3:
        w = math.sqrt(b2[3])
        b = ((c12 - c21) / (4 * w), (c20 - c02) / (4 * w), (c01 - c10) / (4 * w), w)
    elif i == 0:
        x = math.sqrt(b2[0])
        b = (x, (c01 + c10) / (4 * x), (c20 + c02) / (4 * x), (c12 - c21) / (4 * x))
    elif i == 1:
        y = math.sqrt(b2[1])
        b = ((c01 + c10) / (4 * y), y, (c12 + c21) / (4 * y), (c20 - c02) / (4 * y))
    else:
        z = math.sqrt(b2[2])
        b = ((c20 + c02) / (4 * z), (c12 + c21) / (4 * z), z, (c01 - c10) / (4 * z))
    return np.array(b) if b[3] >= 0.0 else -np.array(b)


def dcm_to_mrp(dcm):
    """(3,) MRP with |sigma| <= 1 of the (3, 3) DCM [BN]."""
    return quat_to_mrp(dcm_to_quat(dcm))


def mrp_shadow(sigma):
    """(3,) shadow set -sigma/|sigma|^2 of a non-zero (3,) MRP: the same attitude."""
    s = np.asarray(sigma, dtype=float)
    return -s / (s @ s)


def mrp_switch(sigma):
    """(3,) ``sigma`` itself if |sigma| <= 1, else its shadow set (so the result has |sigma| <= 1)."""
    s = np.asarray(sigma, dtype=float)
    s2 = s @ s
    return -s / s2 if s2 > 1.0 else s


def mrp_compose(sigma_BN, sigma_CB):
    """(3,) MRP sigma_CN of [CN] = [CB][BN] (Schaub & Junkins Eq. 3.162), switched to |sigma| <= 1."""
    return np.array(mrp_compose_tuple(tuple(map(float, sigma_BN)), tuple(map(float, sigma_CB))))


def mrp_relative(sigma_CN, sigma_BN):
    """(3,) MRP sigma_CB of [CB] = [CN][BN]^T (the attitude of C relative to B)."""
    return mrp_compose(-np.asarray(sigma_BN, dtype=float), sigma_CN)


def mrp_angle(sigma):
    """[rad] principal rotation angle, in [0, pi], of the (3,) MRP ``sigma``."""
    s = np.asarray(sigma, dtype=float)
    n = math.sqrt(s @ s)
    phi = 4.0 * math.atan(n)
    return 2.0 * math.pi - phi if phi > math.pi else phi


def mrp_kinematics(sigma):
    """(3, 3) matrix [B(sigma)] of the MRP kinematics sigma_dot = 1/4 [B] omega (Eq. 3.160)."""
    s = np.asarray(sigma, dtype=float)
    s2 = s @ s
    return (1.0 - s2) * np.eye(3) + 2.0 * tilde(s) + 2.0 * np.outer(s, s)


def rotvec_to_mrp(phi_vec):
    """(3,) MRP of a rotation vector ``phi_vec`` = Phi e [rad], |Phi| < 2 pi, switched to |sigma| <= 1."""
    return mrp_switch(np.array(mrp_of_rotation_vector(*map(float, phi_vec))))


def random_mrp(rng):
    """(3,) MRP of a uniformly distributed random attitude drawn from numpy Generator ``rng``."""
    q = rng.standard_normal(4)
    return quat_to_mrp(q)


def mrp_rotate(sigma, v):
    """(x, y, z) floats: ``dcm_BN @ v`` for the MRP ``sigma`` = sigma_BN and a vector ``v`` in N.

    Scalar arithmetic (no 3x3 matrix), the form used on the per-step path of the FMU cores.
    """
    s1, s2, s3 = sigma
    v1, v2, v3 = v
    ss = s1 * s1 + s2 * s2 + s3 * s3
    # [BN] v = v + (8 [s]^2 v - 4 (1 - ss) [s] v) / (1 + ss)^2, with [s] v = s x v
    c1, c2, c3 = s2 * v3 - s3 * v2, s3 * v1 - s1 * v3, s1 * v2 - s2 * v1
    cc1, cc2, cc3 = s2 * c3 - s3 * c2, s3 * c1 - s1 * c3, s1 * c2 - s2 * c1
    k = 1.0 / ((1.0 + ss) * (1.0 + ss))
    a, b = 8.0 * k, 4.0 * (1.0 - ss) * k
    return (v1 + a * cc1 - b * c1, v2 + a * cc2 - b * c2, v3 + a * cc3 - b * c3)


def mrp_of_rotation_vector(p1, p2, p3):
    """(3,) MRP tuple (not switched) of a rotation vector (p1, p2, p3) [rad], |p| < 2 pi."""
    phi = math.sqrt(p1 * p1 + p2 * p2 + p3 * p3)
    if phi < 1e-9:
        return (0.25 * p1, 0.25 * p2, 0.25 * p3)
    k = math.tan(0.25 * phi) / phi
    return (k * p1, k * p2, k * p3)


def mrp_compose_tuple(sigma_BN, sigma_CB):
    """(3,) MRP tuple sigma_CN of [CN] = [CB][BN], switched to |sigma| <= 1 (scalar arithmetic)."""
    a1, a2, a3 = sigma_BN
    b1, b2, b3 = sigma_CB
    na = a1 * a1 + a2 * a2 + a3 * a3
    nb = b1 * b1 + b2 * b2 + b3 * b3
    den = 1.0 + na * nb - 2.0 * (a1 * b1 + a2 * b2 + a3 * b3)
    if abs(den) < 1e-12:
        a1, a2, a3 = -a1 / na, -a2 / na, -a3 / na
        na = 1.0 / na
        den = 1.0 + na * nb - 2.0 * (a1 * b1 + a2 * b2 + a3 * b3)
    c1 = ((1.0 - na) * b1 + (1.0 - nb) * a1 - 2.0 * (b2 * a3 - b3 * a2)) / den
    c2 = ((1.0 - na) * b2 + (1.0 - nb) * a2 - 2.0 * (b3 * a1 - b1 * a3)) / den
    c3 = ((1.0 - na) * b3 + (1.0 - nb) * a3 - 2.0 * (b1 * a2 - b2 * a1)) / den
    cc = c1 * c1 + c2 * c2 + c3 * c3
    if cc > 1.0:
        return (-c1 / cc, -c2 / cc, -c3 / cc)
    return (c1, c2, c3)


def mrp_advance(sigma_BN, omega_B, dt):
    """(3,) MRP tuple after rotating for ``dt`` [s] at the constant body rate ``omega_B`` [rad/s]
    (exact for a constant rate: the body turns by the rotation vector omega dt)."""
    w1, w2, w3 = omega_B
    return mrp_compose_tuple(tuple(sigma_BN), mrp_of_rotation_vector(w1 * dt, w2 * dt, w3 * dt))


def mrp_rate(sigma, omega):
    """(3,) tuple sigma_dot = 1/4 [(1 - s^2) I + 2 [s x] + 2 s s^T] omega, in scalar arithmetic."""
    s1, s2, s3 = sigma
    w1, w2, w3 = omega
    ss = s1 * s1 + s2 * s2 + s3 * s3
    sw = s1 * w1 + s2 * w2 + s3 * w3
    c = 1.0 - ss
    return (0.25 * (c * w1 + 2.0 * (s2 * w3 - s3 * w2) + 2.0 * s1 * sw),
            0.25 * (c * w2 + 2.0 * (s3 * w1 - s1 * w3) + 2.0 * s2 * sw),
            0.25 * (c * w3 + 2.0 * (s1 * w2 - s2 * w1) + 2.0 * s3 * sw))
