"""The Kalman update and what keeps a covariance honest: gating, the update itself (paper Eq. 16-20),
and the repair of a covariance that lost positive definiteness."""

import math

import numpy as np
from .lapack import cholesky_solve, cholesky_whiten, is_positive_definite

#: states above which a covariance is kept symmetric by construction (the calibrating filter's
#: 102): the update by its whitened rows, the propagation's columns from its rows; a smaller one
#: is updated by S^-1 H P and symmetrised (fewer calls: cheaper at its size)
LARGE = 12


def kalman_update(x, P, innovation, H, R, gate=0.0):
    """Kalman update P = (I - K H) P (kept symmetric). Returns (dx, P, accepted, d2) with dx = K e the
    state correction (in the error coordinates of P) and d2 the squared Mahalanobis distance of
    the innovation; with ``gate`` > 0 an update whose d2 exceeds it is refused (dx = 0, P
    unchanged). ``H`` (m, k) acts on the first k states (k <= n; the others' columns are zero);
    ``R`` (m, m). ``x``: None, or an (n,) array to which dx is added (then returned in dx's
    place)."""
    k = H.shape[1]
    HP = H @ P[:k]                               # H P = (P H^T)^T, P symmetric
    S = HP[:, :k] @ H.T
    S += R
    dx, P_new, ok, d2 = solve_update(P, HP, S, innovation, gate)
    if x is None:
        return dx, P_new, ok, d2
    return x + dx, P_new, ok, d2


def solve_update(P, HP, S, innovation, gate=0.0):
    """The update of :func:`kalman_update` from H P (m, n) and the innovation covariance S (m, m)
    already formed. Returns (dx, P, accepted, d2); ``P`` itself is not changed.

    Up to :data:`LARGE` states: S is solved by its Cholesky factor (one LAPACK call,
    fmus.estimators.lapack) for [H P, e] at once, K = (S^-1 H P)^T, P - K H P symmetrised.
    Above: by the factor itself (S = U^T U): with Y = U^-T H P and y = U^-T e, d2 = y . y,
    dx = Y^T y = K e and P - K S K^T = P - Y^T Y, formed as one symmetric rank-m product (BLAS
    syrk; one triangle computed, mirrored), so that a symmetric ``P`` stays symmetric to the
    last bit without a symmetrising pass."""
    n = P.shape[0]
    if n <= LARGE:
        solved, info = cholesky_solve(S, HP, innovation)
        if info != 0:
            return np.zeros(n), P, False, math.inf
        d2 = float(innovation @ solved[:, -1])
        if gate > 0.0 and d2 > gate:
            return np.zeros(n), P, False, d2
        W = solved[:, :-1]                       # S^-1 H P, so K = W^T
        P = P - HP.T @ W                         # P - K S K^T = (I - K H) P
        P = P + P.T                              # kept symmetric (a new array: P += P.T
        P *= 0.5                                 # copies P.T first, as they overlap)
        return innovation @ W, P, True, d2
    whitened, info = cholesky_whiten(S, HP, innovation)
    if info != 0:
        return np.zeros(n), P, False, math.inf
    Yt, y = whitened[:n], whitened[n]            # Y^T (n, m) and y (m,)
    d2 = float(y @ y)
    if gate > 0.0 and d2 > gate:
        return np.zeros(n), P, False, d2
    P_new = Yt @ Yt.T                            # Y^T Y (numpy: syrk for A A^T)
    np.subtract(P, P_new, out=P_new)
    return Yt @ y, P_new, True, d2


def scalar_gate(H, P, e, R, gate):
    """(m,) bool: the rows of a measurement whose rows are independent (each a scalar with its own
    variance ``R`` (m,)) that pass the gate e_i^2 <= gate S_i, S_i = H_i P H_i^T + R_i (all pass
    with ``gate`` <= 0). ``H`` (m, k) on the first k states of ``P``."""
    if gate <= 0.0:
        return np.ones(e.size, dtype=bool)
    k = H.shape[1]
    S = np.einsum("ij,jk,ik->i", H, P[:k, :k], H) + R
    return e * e <= gate * S


def block_gate(H, P, e, R, gate):
    """True if the measurement (rows ``H`` (m, k) on the first k states, innovation ``e``,
    covariance ``R`` (m, m)) passes the gate e^T S^-1 e <= gate as a whole."""
    if gate <= 0.0:
        return True
    k = H.shape[1]
    S = H @ P[:k, :k] @ H.T + R
    return float(e @ np.linalg.solve(S, e)) <= gate


def repair_covariance(P, floor=1e-14, full=True):
    """(P, repaired): P symmetrised, and its eigenvalues raised to ``floor`` if any fell below
    (a Cholesky factorisation decides: it exists exactly when P is positive definite). With
    ``full`` False only the diagonal is checked (a negative variance), the cheap check between
    two full ones of a large covariance."""
    if not full:
        if P.diagonal().min() > 0.0:
            return P, False
    elif is_positive_definite(P):
        return P, False
    P = 0.5 * (P + P.T)
    values, vectors = np.linalg.eigh(P)
    root = vectors * np.sqrt(np.maximum(values, floor))
    return root @ root.T, True                   # V V^T: symmetric to the last bit
