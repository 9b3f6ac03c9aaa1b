"""The filter's state and the parts it is made of.

The state is the attitude (an MRP), the gyro bias and, after them, the states of the parts the
filter was assembled with; the covariance P is in error coordinates: the attitude's (d sigma, or
the rotation dtheta of the multiplicative filter), d b [rad/s], then each part's block in the
order the parts were added (:class:`Layout`). A part declares its size, its initial value and
1-sigma, and the random walk of each of its states [variance per second]; a measurement model
reads the part's values and fills its columns of the Jacobian.
"""

import numpy as np

from ..common.attitude import mrp_compose_tuple, mrp_of_rotation_vector


class FilterState:
    """``sigma`` (3,) MRP of B relative to N, ``bias`` (3,) [rad/s], ``extra`` (n - 6,) the parts'
    states, ``P`` (n, n) their covariance in error coordinates."""

    def __init__(self, n):
        self.sigma = np.zeros(3)
        self.bias = np.zeros(3)
        self.extra = np.zeros(n - 6)
        self.P = np.eye(n)

    def turned(self, dx):
        """A copy with the attitude turned by the body-frame rotation dx[:3] [rad] and dx[3:]
        added to the rest (the retraction the finite-difference Jacobians of the measurement
        models use, :func:`fmus.estimators.measurements.jacobian_fd`)."""
        out = FilterState(self.P.shape[0])
        out.sigma = np.array(mrp_compose_tuple(tuple(map(float, self.sigma)),
                                               mrp_of_rotation_vector(*map(float, dx[:3]))))
        out.bias = self.bias + dx[3:6]
        out.extra = self.extra + dx[6:]
        out.P = self.P
        return out


class Layout:
    """The parts of a filter after the attitude and the bias, with their offsets in the state."""

    def __init__(self):
        self.size = 6
        self.parts = []

    def add(self, part):
        """Place ``part`` after the states so far; returns it (its ``offset`` set)."""
        part.offset = self.size
        self.size += part.size
        self.parts.append(part)
        return part

    def initial(self):
        """(extra (n - 6,), variances (n - 6,)) at the start."""
        if not self.parts:
            return np.zeros(0), np.zeros(0)
        values, stds = zip(*(p.initial() for p in self.parts))
        std = np.concatenate(stds)
        return np.concatenate(values), std * std

    def rates(self):
        """(n - 6,) random-walk variance per second of each part state (None without parts)."""
        if not self.parts:
            return None
        return np.concatenate([np.broadcast_to(p.rates, p.size) for p in self.parts])


class AlbedoScale:
    """The onboard albedo model's overall scale (``albedo_in_model``): one state, starting at 1
    with ``std0``, a random walk of ``rw_std`` [1/sqrt(s)]."""

    size = 1
    name = "albedo_scale"

    def __init__(self, std0, rw_std):
        self.std0 = float(std0)
        self.rates = np.array([float(rw_std) ** 2])
        self.offset = None

    def initial(self):
        return np.ones(1), np.array([self.std0])

    def value(self, state):
        return float(state.extra[self.offset - 6])


class NominalPhotodiodes:
    """The photodiodes as the constellation file states them: no states. ``values`` gives their
    gain g_i = I_max,i scale_i [A], normals (k, 3) and bias [A]; ``fill`` adds no columns."""

    size = 0
    name = "photodiodes"
    has_bias = False

    def __init__(self, constellation):
        self.gain = constellation.i_max * constellation.scale
        self.normals = constellation.normals_B
        self.bias = constellation.bias
        self.offset = None
        self.rates = np.zeros(0)

    def initial(self):
        return np.zeros(0), np.zeros(0)

    def values(self, state):
        """(gain (k,) [A], normals (k, 3), bias (k,) [A]) the measurement models use."""
        return self.gain, self.normals, self.bias

    def fill(self, H, state, idx, kg, cosine, s_B, slope=None):
        """Add the columns of these states to the rows ``H`` of the photodiodes ``idx`` (none)."""
        return H

    def published(self, state, constellation):
        """{output: list}: the constellation file's values, known exactly (1-sigma 0)."""
        k = len(constellation)
        zero = [0.0] * k
        return {"css_scale_est": constellation.scale.tolist(),
                "css_bias_est": constellation.bias.tolist(),
                "css_normals_est_B": constellation.normals_B.ravel().tolist(),
                "css_bias_std": zero, "css_scale_std": zero, "css_normal_std": zero}
