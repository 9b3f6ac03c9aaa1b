"""Small rotation algebra of the attitude filters: the Jacobians the propagators and the measurement
models are made of.

Conventions: ``sigma`` = sigma_BN, the MRP of B relative to N; [BN(sigma)] maps N components to B.
A rotation error dtheta [rad] is body-frame: the truth is the estimate turned by dtheta,
[BN]_true = R(dtheta) [BN], with R(v) = I - [v x] + ... the DCM of the rotation vector v. Then a
vector w_B = [BN] v_N changes by d w_B = [w_B x] dtheta, and for a change d sigma of the MRP the
body turns by dtheta = G(sigma) d sigma with G = 4 B(sigma)^T / (1 + |sigma|^2)^2.

The per-step code works on 3-vectors as tuples of floats and on 3x3 matrices as nested lists:
numpy's cost per call exceeds the arithmetic of matrices this small.
"""

import math

import numpy as np

from ..common.attitude import dcm_to_quat, mrp_to_dcm
from .kalman import LARGE


def cross_rows(w, G):
    """[w x] G for a 3-vector ``w`` and a 3x3 nested list ``G`` (nested list)."""
    w1, w2, w3 = w
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = G
    return [[w2 * c0 - w3 * b0, w2 * c1 - w3 * b1, w2 * c2 - w3 * b2],
            [w3 * a0 - w1 * c0, w3 * a1 - w1 * c1, w3 * a2 - w1 * c2],
            [w1 * b0 - w2 * a0, w1 * b1 - w2 * a1, w1 * b2 - w2 * a2]]


def matmul3(A, B):
    """A B for 3x3 nested lists."""
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return [[a0 * b00 + a1 * b10 + a2 * b20, a0 * b01 + a1 * b11 + a2 * b21,
             a0 * b02 + a1 * b12 + a2 * b22] for a0, a1, a2 in A]


def rotation_gain(s1, s2, s3):
    """G = 4 B(sigma)^T / (1 + |sigma|^2)^2 (nested list): a change d sigma of the MRP turns B by
    the body-frame angle G d sigma."""
    ss = s1 * s1 + s2 * s2 + s3 * s3
    k = 4.0 / ((1.0 + ss) * (1.0 + ss))
    c = (1.0 - ss) * k
    k2 = 2.0 * k
    return [[c + k2 * s1 * s1, k2 * (s1 * s2 + s3), k2 * (s1 * s3 - s2)],
            [k2 * (s2 * s1 - s3), c + k2 * s2 * s2, k2 * (s2 * s3 + s1)],
            [k2 * (s3 * s1 + s2), k2 * (s3 * s2 - s1), c + k2 * s3 * s3]]


IDENTITY3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def rotation_increment(bias, omega_start, omega_end, dt):
    """(phi, mean rate): the rotation vector [rad] the body turns by over ``dt`` [s] with the gyro
    samples ``omega_start``, ``omega_end`` [rad/s] less ``bias`` at both ends, the rate linear
    between them: phi = (w0 + w1) dt / 2 + (w0 x w1) dt^2 / 12 (3 floats each; the mean rate and
    the coning term of phi_dot = omega + phi x omega / 2, exact for a constant rate)."""
    b1, b2, b3 = bias
    o0, o1 = omega_start, omega_end
    a1, a2, a3 = o0[0] - b1, o0[1] - b2, o0[2] - b3
    c1, c2, c3 = o1[0] - b1, o1[1] - b2, o1[2] - b3
    m1, m2, m3 = 0.5 * (a1 + c1), 0.5 * (a2 + c2), 0.5 * (a3 + c3)
    k = dt * dt / 12.0
    return ((m1 * dt + k * (a2 * c3 - a3 * c2), m2 * dt + k * (a3 * c1 - a1 * c3),
             m3 * dt + k * (a1 * c2 - a2 * c1)), (m1, m2, m3))


def increment_bias_jacobian(omega_start, omega_end, dt):
    """d phi / d bias (nested list) of :func:`rotation_increment`: -dt I + dt^2 / 12 [(w1 - w0) x]
    (the bias cancels in w1 - w0)."""
    k = dt * dt / 12.0
    d1, d2, d3 = (k * (omega_end[0] - omega_start[0]), k * (omega_end[1] - omega_start[1]),
                  k * (omega_end[2] - omega_start[2]))
    return [[-dt, -d3, d2], [d3, -dt, -d1], [-d2, d1, -dt]]


def mrp_of_rotation_vector_jacobian(p1, p2, p3):
    """(m, d m / d phi): the MRP m = tan(|phi| / 4) phi / |phi| of the rotation vector phi [rad]
    (3 floats) and its Jacobian (nested list), k I + (k' / |phi|) phi phi^T with
    k = tan(|phi| / 4) / |phi|."""
    tt = p1 * p1 + p2 * p2 + p3 * p3
    theta = math.sqrt(tt)
    if theta < 1e-3:                      # the series: k = 1/4 + theta^2 / 192, k'/theta = 1/96
        k, kk = 0.25 + tt / 192.0, 1.0 / 96.0 + tt / 480.0
    else:
        t = math.tan(0.25 * theta)
        k = t / theta
        kk = (0.25 * theta * (1.0 + t * t) - t) / (tt * theta)
    return ((k * p1, k * p2, k * p3),
            [[k + kk * p1 * p1, kk * p1 * p2, kk * p1 * p3],
             [kk * p2 * p1, k + kk * p2 * p2, kk * p2 * p3],
             [kk * p3 * p1, kk * p3 * p2, k + kk * p3 * p3]])


def mrp_compose_jacobians(a, b):
    """(c, dc/da, dc/db) of the MRP composition c = a (+) b ([CN] = [CB(b)][BN(a)], Schaub and
    Junkins Eq. 3.162) *without* the switch to |c| <= 1, so that c follows a continuously;
    a, b, c: 3 floats; the Jacobians nested lists.

    c = N / D, N = (1 - |a|^2) b + (1 - |b|^2) a - 2 b x a, D = 1 + |a|^2 |b|^2 - 2 a . b;
    dN/da = -2 b a^T + (1 - |b|^2) I - 2 [b x], dD/da = 2 |b|^2 a^T - 2 b^T,
    dN/db = -2 a b^T + (1 - |a|^2) I + 2 [a x], dD/db = 2 |a|^2 b^T - 2 a^T, and
    dc/dx = (dN/dx - c dD/dx) / D."""
    a1, a2, a3 = a
    b1, b2, b3 = b
    na = a1 * a1 + a2 * a2 + a3 * a3
    nb = b1 * b1 + b2 * b2 + b3 * b3
    inv = 1.0 / (1.0 + na * nb - 2.0 * (a1 * b1 + a2 * b2 + a3 * b3))
    x1, x2, x3 = b2 * a3 - b3 * a2, b3 * a1 - b1 * a3, b1 * a2 - b2 * a1          # b x a
    ia, ib = 1.0 - nb, 1.0 - na
    c1 = (ib * b1 + ia * a1 - 2.0 * x1) * inv
    c2 = (ib * b2 + ia * a2 - 2.0 * x2) * inv
    c3 = (ib * b3 + ia * a3 - 2.0 * x3) * inv
    # dD/da = 2 |b|^2 a - 2 b and dD/db = 2 |a|^2 b - 2 a (as rows), each entry written out:
    # Ja_ij = (dN/da_ij - c_i dD/da_j) / D, dN/da = (1 - |b|^2) I - 2 b a^T - 2 [b x]
    p1, p2, p3 = 2.0 * (nb * a1 - b1), 2.0 * (nb * a2 - b2), 2.0 * (nb * a3 - b3)
    q1, q2, q3 = 2.0 * (na * b1 - a1), 2.0 * (na * b2 - a2), 2.0 * (na * b3 - a3)
    u1, u2, u3 = 2.0 * b1, 2.0 * b2, 2.0 * b3
    v1, v2, v3 = 2.0 * a1, 2.0 * a2, 2.0 * a3
    Ja = [[(ia - u1 * a1 - c1 * p1) * inv, (-u1 * a2 + u3 - c1 * p2) * inv,
           (-u1 * a3 - u2 - c1 * p3) * inv],
          [(-u2 * a1 - u3 - c2 * p1) * inv, (ia - u2 * a2 - c2 * p2) * inv,
           (-u2 * a3 + u1 - c2 * p3) * inv],
          [(-u3 * a1 + u2 - c3 * p1) * inv, (-u3 * a2 - u1 - c3 * p2) * inv,
           (ia - u3 * a3 - c3 * p3) * inv]]
    # dN/db = (1 - |a|^2) I - 2 a b^T + 2 [a x]
    Jb = [[(ib - v1 * b1 - c1 * q1) * inv, (-v1 * b2 - v3 - c1 * q2) * inv,
           (-v1 * b3 + v2 - c1 * q3) * inv],
          [(-v2 * b1 + v3 - c2 * q1) * inv, (ib - v2 * b2 - c2 * q2) * inv,
           (-v2 * b3 - v1 - c2 * q3) * inv],
          [(-v3 * b1 - v2 - c3 * q1) * inv, (-v3 * b2 + v1 - c3 * q2) * inv,
           (ib - v3 * b3 - c3 * q3) * inv]]
    return (c1, c2, c3), Ja, Jb


def so3_right_jacobian(p1, p2, p3):
    """J_r(phi) = I - (1 - cos t) / t^2 [phi x] + (t - sin t) / t^3 [phi x]^2 (nested list),
    t = |phi|: how a change of the rotation vector phi [rad] shows as a body-frame rotation after
    it (the series for t < 1e-4)."""
    tt = p1 * p1 + p2 * p2 + p3 * p3
    if tt < 1e-8:
        a, b = 0.5 - tt / 24.0, 1.0 / 6.0 - tt / 120.0
    else:
        t = math.sqrt(tt)
        a, b = (1.0 - math.cos(t)) / tt, (t - math.sin(t)) / (tt * t)
    # [phi x]^2 = phi phi^T - |phi|^2 I
    return [[1.0 + b * (p1 * p1 - tt), a * p3 + b * p1 * p2, -a * p2 + b * p1 * p3],
            [-a * p3 + b * p2 * p1, 1.0 + b * (p2 * p2 - tt), a * p1 + b * p2 * p3],
            [a * p2 + b * p3 * p1, -a * p1 + b * p3 * p2, 1.0 + b * (p3 * p3 - tt)]]


def turn_attitude_rows(P, M):
    """P <- T P T^T in place, for the ``T`` that is the identity but for its attitude rows
    [M 0] (``M`` (3, w), w >= 3: the attitude's new error as a combination of the first w
    states'); returns P. Only the attitude rows and columns change. Up to
    :data:`fmus.estimators.kalman.LARGE` states as two products, rows P[:3] <- M P[:w] then columns
    P[:, :3] <- P[:, :w] M^T (symmetric to rounding; the update symmetrises); above, the rows
    A = M P[:w], the columns their transpose (P symmetric), the attitude block A[:, :w] M^T
    symmetrised, so that a symmetric P stays symmetric to the last bit."""
    w = M.shape[1]
    if P.shape[0] <= LARGE:
        P[:3] = M @ P[:w]
        P[:, :3] = P[:, :w] @ M.T
        return P
    A = M @ P[:w]
    B = A[:, :w] @ M.T
    P[:3] = A
    P[3:, :3] = A[:, 3:].T
    block = P[:3, :3]
    np.add(B, B.T, out=block)
    block *= 0.5
    return P


def shadow_switch(sigma, P):
    """(sigma (3,), P) after switching to the shadow set when |sigma| > 1, with the covariance
    mapped by J = d sigma_s / d sigma = (2 sigma sigma^T - |sigma|^2 I) / |sigma|^4 (Karlgaard and
    Schaub 2009) on the attitude rows and columns; else unchanged (sigma as an array)."""
    array = isinstance(sigma, np.ndarray)
    s1, s2, s3 = sigma.tolist() if array else sigma      # (Python floats: cheaper arithmetic)
    ss = s1 * s1 + s2 * s2 + s3 * s3
    if ss <= 1.0:
        return (sigma if array else np.array((s1, s2, s3))), P
    s = np.array([s1, s2, s3])
    J = (2.0 * np.outer(s, s) - ss * np.eye(3)) / (ss * ss)
    return -s / ss, turn_attitude_rows(P.copy(), J)


def attitude_error(sigma_est, sigma_true):
    """(angle [rad], rotation vector (3,) [rad] in B) of the estimate relative to the truth."""
    d = mrp_to_dcm(sigma_est) @ mrp_to_dcm(sigma_true).T
    q = dcm_to_quat(d)
    angle = 2.0 * math.atan2(float(np.linalg.norm(q[:3])), float(q[3]))
    vec = q[:3] * (angle / max(1e-300, math.sin(angle / 2.0))) if angle > 1e-12 else 2.0 * q[:3]
    return angle, vec


def rotation_vector_between(sigma_from, sigma_to):
    """(3,) rotation vector dtheta [rad], body-frame, that turns ``sigma_from`` into ``sigma_to``:
    [BN(sigma_to)] = R(dtheta) [BN(sigma_from)] (the multiplicative filters' minus)."""
    return attitude_error(sigma_to, sigma_from)[1]
