"""The reading of a real photodiode, whose current cannot be negative: the moments of a clipped
Gaussian, shared by the attitude filters and the AR albedo estimator."""

import math

import numpy as np
from scipy.special import ndtr as _ndtr

_SQRT2PI = math.sqrt(2.0 * math.pi)


def clipped_gaussian(mu, std):
    """(mean, variance, d mean / d mu) of max(0, X) for X ~ N(mu, std^2): the reading of a
    photodiode whose current cannot be negative, for an expected current ``mu`` [A] (a float or
    an array) and noise ``std`` > 0 [A]. mean = mu Phi(a) + std phi(a), a = mu / std;
    variance = E[max(0, X)^2] - mean^2 = std^2 Phi(a) + mean (mu - mean);
    d mean / d mu = Phi(a)."""
    a = np.asarray(mu, dtype=float) * (1.0 / std)
    cdf = _ndtr(a)
    mean = mu * cdf + np.exp(a * a * -0.5) * (std / _SQRT2PI)
    var = (std * std) * cdf + mean * (mu - mean)
    return mean, np.maximum(var, 1e-12 * std * std), cdf
