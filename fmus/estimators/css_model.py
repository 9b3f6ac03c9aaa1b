"""The estimators' model of the CSS constellation's sun vector (paper Eq. 5 and 25, noise-free).

For a unit sun vector s in B, photodiode i contributes I_max,i k (n_i . s) when s is inside its
field of view (n_i . s > 0 and n_i . s >= cos fov_i), with k = f (AU / d)^2 the shadow and distance
factor. The platform vector is

    y(s) = sum_i I_max,i k (n_i . s) n_i = k M(s) s,   M(s) = sum_{i lit by s} I_max,i n_i n_i^T.

y is not parallel to s unless the lit photodiodes are isotropic, which is why a normalised y_css
is a poor sun direction; the filters compare y_css with y(s) instead, and the SVD recovers s by
inverting the model (:class:`SunFromCss`).
"""

import numpy as np

from ..common.constants import AU


def lit(constellation, s_B):
    """(k,) bool: the photodiodes that see the unit sun vector ``s_B``."""
    c = constellation.normals_B @ s_B
    return (c > 0.0) & (c >= constellation.cos_fov)


def predicted_vector(constellation, s_B, factor=1.0):
    """[A] (3,) the noise-free direct-sun CSS vector y(s) (Eq. 5, 25) for the unit vector ``s_B``.

    ``factor``: shadow fraction times (AU / d_sun)^2.
    """
    c = constellation.normals_B @ s_B
    on = (c > 0.0) & (c >= constellation.cos_fov)
    weights = np.where(on, constellation.i_max * constellation.scale * c, 0.0) * factor
    return weights @ constellation.normals_B


def vector_and_jacobian(constellation, s_B, factor=1.0):
    """(y(s) (3,), dy/ds (3, 3)) in one pass (the filter's measurement model and its Jacobian)."""
    n = constellation.normals_B
    c = n @ s_B
    gain = np.where((c > 0.0) & (c >= constellation.cos_fov),
                    constellation.i_max * constellation.scale * factor, 0.0)
    weighted = n * gain[:, None]
    return (gain * c) @ n, weighted.T @ n


def flux_factor(shadow, sun_distance):
    """k = f (AU / d)^2 for the shadow fraction ``shadow`` and the distance [m] to the sun."""
    return float(shadow) * (AU / float(sun_distance)) ** 2


def _sphere(n):
    """(n, 3) nearly uniform unit vectors (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


class SunFromCss:
    """Unit sun vector from a CSS vector y by inverting the constellation model.

    For a fixed set L of lit photodiodes the model is linear, y = k M_L s. The sets that occur are
    collected once per constellation from 20,000 directions; per call every set's solution
    s_L = M_L^-1 y / k is normalised and the one whose own lit set is L (consistent) with the
    smallest residual |y - k M_L s_L| wins. For a noise-free y this returns the true s exactly.
    """

    def __init__(self, constellation, samples=20000):
        self.constellation = constellation
        c = _sphere(samples) @ constellation.normals_B.T
        on = (c > 0.0) & (c >= constellation.cos_fov)
        patterns = np.unique(on, axis=0)
        weights = constellation.i_max * constellation.scale
        m = np.einsum("pk,ki,kj->pij", patterns * weights, constellation.normals_B,
                      constellation.normals_B)
        good = np.abs(np.linalg.det(m)) > 1e-9        # at least three independent normals
        self.patterns = patterns[good]
        self.matrices = m[good]
        self.inverses = np.linalg.inv(self.matrices)

    def __call__(self, y_B, factor=1.0):
        """(3,) unit sun vector for ``y_B`` [A] and the flux factor k; ``None`` if y vanishes."""
        y = np.asarray(y_B, dtype=float)
        if not (float(y @ y) > 1e-18 and factor > 0.0):
            return None
        s = self.inverses @ (y / factor)                # (p, 3)
        s /= np.linalg.norm(s, axis=1)[:, None]
        c = s @ self.constellation.normals_B.T
        consistent = np.all(((c > 0.0) & (c >= self.constellation.cos_fov)) == self.patterns,
                            axis=1)
        residual = y[None, :] - factor * np.einsum("pij,pj->pi", self.matrices, s)
        cost = np.einsum("pi,pi->p", residual, residual)
        cost = np.where(consistent, cost, cost + 1e6)   # prefer consistent solutions
        best = int(np.argmin(cost))
        self.last_matrix = self.matrices[best] * factor  # k M_L of the chosen lit set
        return s[best]

    def angular_std(self, s_B, vector_std):
        """[rad] 1-sigma angular error of the last solution ``s_B`` for a CSS vector noise of
        ``vector_std`` [A] per component: the noise over the weaker tangent gain of k M_L."""
        tangent = np.eye(3) - np.outer(s_B, s_B)
        gains = np.linalg.eigvalsh(tangent @ self.last_matrix @ tangent)
        return vector_std / max(gains[1], 1e-9)       # gains[0] is the radial zero
