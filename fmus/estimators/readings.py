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


def clipped_gaussian(mu, std):
    """(mean, variance, d mean / d mu) of max(0, X) for X ~ N(mu, std^2): the reading of a
    photodiode whose current cannot be negative, for an expected current ``mu`` [A] (a float or
    an array) and noise ``std`` > 0 [A]. mean = mu Phi(a) + std phi(a), a = mu / std;
    variance = E[max(0, X)^2] - mean^2 = std^2 Phi(a) + mean (mu - mean);
    d mean / d mu = Phi(a)."""
    array = isinstance(mu, np.ndarray) and mu.ndim > 0
    a = (mu if array else np.array(mu, dtype=float, ndmin=1)) * (1.0 / std)
    cdf = normal_cdf(a)
    a *= a
    a *= -0.5
    mean = np.exp(a, out=a)                        # the density, then the mean, in place
    mean *= std / _SQRT2PI
    mean += mu * cdf
    var = (std * std) * cdf + mean * (mu - mean)
    np.maximum(var, 1e-12 * std * std, out=var)
    if not array and np.ndim(mu) == 0:
        return float(mean[0]), float(var[0]), float(cdf[0])
    return mean, var, cdf
