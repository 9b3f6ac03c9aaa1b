"""Offline tools for the AR albedo model (not part of any FMU): a least-squares AR(p) fit and the
choice of its order by Akaike's criterion, for series logged from a run."""

import math

import numpy as np


def ar_fit(z, p):
    """Least-squares AR(p) fit of the series ``z`` (n,): (phi (p,), residual variance)."""
    z = np.asarray(z, dtype=float)
    if z.size <= 2 * p:
        raise ValueError(f"an AR({p}) fit needs more than {2 * p} samples, got {z.size}")
    x = np.column_stack([z[p - i - 1:z.size - i - 1] for i in range(p)])
    target = z[p:]
    phi, *_ = np.linalg.lstsq(x, target, rcond=None)
    residual = target - x @ phi
    return phi, float(residual @ residual / residual.size)


def aic_order(z, p_max=8):
    """AR order 1..p_max minimising Akaike's criterion n ln(sigma_p^2) + 2 p over the series ``z``
    (each order fitted on the same samples, the last n - p_max)."""
    z = np.asarray(z, dtype=float)
    best, best_aic = 1, math.inf
    n = z.size - p_max
    for p in range(1, p_max + 1):
        _, var = ar_fit(z[p_max - p:], p)
        aic = n * math.log(max(var, 1e-300)) + 2 * p
        if aic < best_aic:
            best, best_aic = p, aic
    return best
