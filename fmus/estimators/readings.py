"""The reading of a real photodiode, whose current cannot be negative: the moments of a clipped
Gaussian, shared by the attitude filters and the AR albedo estimator."""

import math

import numpy as np

_SQRT2PI = math.sqrt(2.0 * math.pi)
_MINUS_SQRT_HALF = -math.sqrt(0.5)


def normal_cdf(a):
    """Phi(a) = erfc(-a / sqrt 2) / 2 of an array ``a`` (a new array of its shape), by the C
    library's ``erfc`` (Python's math.erfc) element by element: numpy has no erfc, and scipy's
    ``ndtr`` costs 0.2-0.3 s of import. Against scipy.special.ndtr (tests/test_photodiodes.py):
    within 2.3e-16 absolutely (one unit in the last place of 1) and 3e-14 relatively down to
    Phi = 1e-197 (a >= -30), not bit for bit (another erfc)."""
    z = a * _MINUS_SQRT_HALF
    cdf = np.fromiter(map(math.erfc, z.ravel().tolist()), float, z.size).reshape(z.shape)
    cdf *= 0.5
    return cdf


class ClippedWork:
    """Rows for :func:`clipped_gaussian` on (n,) arrays at the noise ``std`` [A]: the three
    outputs and two scratch rows, overwritten by every call, and its constants, as rows of n equal
    values (``rows``: a product with a row costs less than one with a Python float, and gives the
    same number) or as Python floats (a one-off call: nothing more to allocate)."""

    def __init__(self, std, n, rows=True):
        std = float(std)
        self.std, self.n = std, int(n)

        def const(value):
            return np.full(self.n, value) if rows else value
        self.inv_std, self.minus_sqrt_half = const(1.0 / std), const(_MINUS_SQRT_HALF)
        self.half, self.minus_half = const(0.5), const(-0.5)
        self.density_scale, self.var_scale = const(std / _SQRT2PI), const(std * std)
        self.var_floor = const(1e-12 * std * std)
        self.mean, self.var, self.cdf = np.empty(n), np.empty(n), np.empty(n)
        self.a, self.z = np.empty(n), np.empty(n)


def clipped_gaussian(mu, std, work=None):
    """(mean, variance, d mean / d mu) of max(0, X) for X ~ N(mu, std^2): the reading of a
    photodiode whose current cannot be negative, for an expected current ``mu`` [A] (a float or
    an array) and noise ``std`` > 0 [A]. mean = mu Phi(a) + std phi(a), a = mu / std;
    variance = E[max(0, X)^2] - mean^2 = std^2 Phi(a) + mean (mu - mean);
    d mean / d mu = Phi(a). ``work``: a :class:`ClippedWork` of ``std`` and mu's length (1-D),
    whose rows are returned (the same numbers, fewer allocations)."""
    if work is not None:
        return _clipped(mu, work)
    array = isinstance(mu, np.ndarray) and mu.ndim > 0
    m = mu if array else np.array(mu, dtype=float, ndmin=1)
    flat = m.ravel()
    mean, var, cdf = _clipped(flat, ClippedWork(std, flat.size, rows=False))
    if not array and np.ndim(mu) == 0:
        return float(mean[0]), float(var[0]), float(cdf[0])
    return mean.reshape(m.shape), var.reshape(m.shape), cdf.reshape(m.shape)


def _clipped(mu, w):
    """:func:`clipped_gaussian` of the (n,) ``mu`` into the rows of the ClippedWork ``w``."""
    a = np.multiply(mu, w.inv_std, out=w.a)
    z = np.multiply(a, w.minus_sqrt_half, out=w.z)
    cdf = w.cdf
    cdf[...] = list(map(math.erfc, z.tolist()))
    cdf *= w.half
    a *= a
    a *= w.minus_half
    np.exp(a, out=a)                               # the density
    mean = np.multiply(a, w.density_scale, out=w.mean)
    np.multiply(mu, cdf, out=a)
    mean += a
    var = np.multiply(w.var_scale, cdf, out=w.var)
    np.subtract(mu, mean, out=a)
    a *= mean
    var += a
    np.maximum(var, w.var_floor, out=var)
    return mean, var, cdf
