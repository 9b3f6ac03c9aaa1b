"""The photodiodes with the albedo in the measurement model (``albedo_in_model``,
docs/albedo-signal.md): the albedo each photodiode receives, predicted by an onboard albedo model
at the estimated attitude, becomes a measurement of the full attitude.

Photodiode i reads I_i = max(0, mu_i + e_i), e_i ~ N(0, noise_std^2), with
mu_i = k g_i (n_i . s_B) [in its field of view] + bias_i + scale I_alb,i(sigma): I_alb and its
rows n_i^T [w_i x] from :class:`fmus.estimators.onboard_albedo.OnboardAlbedo`, ``scale`` the
:class:`fmus.estimators.parts.AlbedoScale` state. h_i is the clipped reading's mean, its rows the
slope Phi(mu_i / noise_std) times those of mu_i, and R_i its variance plus the onboard model's
error, (model_rel_std scale I_alb,i)^2 times the white-noise equivalent of that error's
correlation time ``model_tau`` [s] at the step (the error persists from step to step).
Used: every photodiode with a finite current that the sun lights or the onboard albedo reaches,
except those whose field-of-view edge is within ``margin_sigmas`` 1-sigma of the predicted sun
direction (the current jumps there).
"""

import numpy as np

from ..common.attitude import mrp_rotate
from ..css_albedo.constellation import in_field_of_view
from .measurements import MeasurementModel, sun_direction_std, white_equivalent
from .readings import clipped_gaussian
from .rotation import cross_rows


class PhotodiodesWithAlbedo(MeasurementModel):
    """The clipped photodiode readings with the onboard albedo in their model (module docstring).

    ``PhotodiodesWithAlbedo(n, constellation, photodiodes, scale, onboard, noise_std,
    model_rel_std, model_tau, margin_sigmas=3.0)``: ``photodiodes`` and ``scale`` the parts
    (gain/normals/bias; the albedo scale state), ``onboard`` the onboard albedo model."""

    block = False
    gain_applied = True

    def __init__(self, n, constellation, photodiodes, scale, onboard, noise_std, model_rel_std,
                 model_tau, margin_sigmas=3.0):
        self.n = n
        self.fov, self.cos_fov = constellation.fov, constellation.cos_fov
        self.photodiodes, self.scale, self.onboard = photodiodes, scale, onboard
        self.noise_std = float(noise_std)
        self.model_rel_std = float(model_rel_std)
        self.tau = float(model_tau)
        self.margin_sigmas = float(margin_sigmas)
        self.correlated, self.dt = 1.0, None
        self._cache = None

    def set_step(self, dt):
        if dt != self.dt:
            self.dt = dt
            self.correlated = white_equivalent(self.tau, dt)

    def _model(self, state, sample, jacobian=True):
        """(s_B (3,), cosines (k,), lit (k,), I_alb (k,), W (k, 3) or None) at ``state``."""
        sigma = tuple(map(float, state.sigma))
        s_B = np.array(mrp_rotate(sigma, sample.s_N))
        _, normals, _ = self.photodiodes.values(state)
        c = normals @ s_B
        r_N, r_S, gmst = sample.geometry
        I_alb, W = self.onboard.currents(np.array(sigma), r_N, r_S, gmst, jacobian=jacobian)
        return s_B, c, in_field_of_view(c, self.cos_fov), I_alb, W

    def select(self, state, sample, model=None, G=None):
        if sample.currents is None or sample.geometry is None:
            return None
        s_B, c, lit, I_alb, _ = model or self._model(state, sample, jacobian=False)
        std = sun_direction_std(state.P[:3, :3], tuple(s_B), G or _THETA)
        margin = self.margin_sigmas * std
        away = np.abs(np.arccos(np.clip(c, -1.0, 1.0)) - self.fov) >= margin
        lit = lit & (sample.factor > 0.0)
        return np.flatnonzero(np.isfinite(sample.currents) & away & (lit | (I_alb > 0.0)))

    def measure(self, sample, idx):
        return sample.currents[idx]

    def _mu(self, state, sample, idx, model):
        s_B, c, lit, I_alb, _ = model
        gain, _, bias = self.photodiodes.values(state)
        kg = sample.factor * gain
        return kg * c * lit + bias + self.scale.value(state) * I_alb, kg

    def predict(self, state, sample, idx):
        model = self._model(state, sample, jacobian=False)
        mu, _ = self._mu(state, sample, idx, model)
        return clipped_gaussian(mu[idx], self.noise_std)[0]

    def variance(self, state, sample, idx, model=None):
        model = model or self._model(state, sample, jacobian=False)
        mu, _ = self._mu(state, sample, idx, model)
        var = clipped_gaussian(mu[idx], self.noise_std)[1]
        err = self.model_rel_std * self.scale.value(state) * model[3][idx]
        return var + self.correlated * err * err

    def rows(self, state, sample, G=None):
        """The analytic rows; ``G``: the propagator's gain, with which the predicted sun
        direction's 1-sigma (the margin) is taken from P."""
        if sample.currents is None or sample.geometry is None:
            return None
        model = self._model(state, sample)
        idx = self.select(state, sample, model, G)
        if idx.size == 0:
            return None
        s_B, c, lit, I_alb, W = model
        mu, kg = self._mu(state, sample, idx, model)
        mean, var, slope = clipped_gaussian(mu[idx], self.noise_std)
        _, normals, _ = self.photodiodes.values(state)
        n_used = normals[idx]
        scale = self.scale.value(state)
        H = np.zeros((idx.size, self.n))
        Gm = np.array(G or _THETA)            # the rows on the propagator's coordinates
        direct = (kg[idx] * lit[idx])[:, None] * (n_used @ np.array(cross_rows(tuple(s_B),
                                                                               G or _THETA)))
        H[:, :3] = slope[:, None] * (direct + scale * (np.cross(n_used, W[idx]) @ Gm))
        H[:, self.scale.offset] = slope * I_alb[idx]
        self.photodiodes.fill(H, state, idx, kg[idx] * lit[idx], c[idx], s_B, slope)
        err = self.model_rel_std * scale * I_alb[idx]
        return sample.currents[idx] - mean, H, var + self.correlated * err * err, idx


_THETA = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
