"""The attitude filters' measurement models (paper Eq. 10, 13-15, 25, 26): each gives, for one
sample, the innovations, the Jacobian rows and the noise variances of the measurements it uses.

A model's Jacobian is on the error coordinates of :class:`fmus.estimators.parts.FilterState` with
the attitude as the body-frame rotation dtheta (a vector w_B = [BN] v_N changes by [w_B x]
dtheta); the filter multiplies those three columns by the propagator's gain (G = d theta /
d sigma on MRPs, the identity in the multiplicative filter). Every model also states its
measurement function (``select``, ``measure``, ``predict``, ``variance``); its analytic ``rows``
are checked against :func:`jacobian_fd`, the finite-difference Jacobian of ``predict``, which is
what :meth:`MeasurementModel.rows` uses for a model that gives no analytic one.

``block``: the rows are gated together (a vector sensor) or one by one (independent photodiodes).
"""

import math

import numpy as np

from ..common.attitude import mrp_rotate
from .css_model import vector_and_jacobian
from .readings import clipped_gaussian
from .rotation import cross_rows


class Sample:
    """What one step measured, as the models read it: ``s_N`` (unit sun vector in N), ``factor``
    (shadow fraction times (AU / d)^2; 0 without a sun update), ``B_meas`` [T] (in B) and
    ``B_ref`` [T] (in N) or None, ``vector`` [A] (the CSS vector less the albedo vector) or None,
    ``currents``, ``removed`` [A] (k,), ``net`` [A] (k,) the currents less the removed albedo,
    and ``removed_var`` [A^2] (k,) or None, ``geometry``
    (r_BN_N [m], r_SN_N [m], gmst [rad]) for the onboard albedo model."""

    s_N = factor = B_meas = B_ref = vector = currents = removed = removed_var = None
    geometry = None
    _net = None

    @property
    def net(self):
        """[A] (k,) the currents less the removed albedo (formed once)."""
        if self._net is None:
            self._net = self.currents - self.removed
        return self._net

    @net.setter
    def net(self, value):
        self._net = value


class MeasurementModel:
    """Base: the measurement function, and rows from its finite-difference Jacobian."""

    block = True
    size = 3
    kind = "css"
    gain_applied = False          # True: ``rows`` are on the propagator's coordinates (times G)

    def select(self, state, sample):
        """Indices of the measurements used at this state, or None (not measured)."""
        return np.arange(self.size)

    def rows(self, state, sample, G=None):
        """(e (m,), H (m, n), R (m, m) or (m,) variances, idx) or None, the rows on the body-frame
        rotation (the analytic ``rows`` of a model with ``gain_applied`` give them on the
        propagator's coordinates, times its gain ``G``, None: the identity)."""
        idx = self.select(state, sample)
        if idx is None or len(idx) == 0:
            return None
        e = self.measure(sample, idx) - self.predict(state, sample, idx)
        return e, jacobian_fd(self, state, sample, idx), self.variance(state, sample, idx), idx


def jacobian_fd(model, state, sample, idx, step=1e-7):
    """(m, n) central differences of ``model.predict`` at ``state``, the attitude columns on the
    body-frame rotation (:meth:`FilterState.turned`), for the measurements ``idx``."""
    n = state.P.shape[0]
    H = np.empty((len(idx), n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = step
        H[:, j] = (model.predict(state.turned(d), sample, idx)
                   - model.predict(state.turned(-d), sample, idx)) / (2.0 * step)
    return H


class Magnetometer(MeasurementModel):
    """B_meas = [BN] B_N + e (Eq. 26), e ~ N(0, tam_noise_std^2 I)."""

    kind = "tam"
    gain_applied = True

    def __init__(self, n, tam_noise_std):
        self.n = n
        self.R = np.eye(3) * float(tam_noise_std) ** 2
        self.R_diagonal = self.R.diagonal().copy()       # R is diagonal: the policy adds this

    def select(self, state, sample):
        return None if sample.B_meas is None else np.arange(3)

    def measure(self, sample, idx):
        return np.array(sample.B_meas)

    def predict(self, state, sample, idx):
        return np.array(mrp_rotate(state.sigma.tolist(), sample.B_ref))

    def variance(self, state, sample, idx):
        return self.R

    def rows(self, state, sample, G=None):
        if sample.B_meas is None:
            return None
        b = mrp_rotate(state.sigma.tolist(), sample.B_ref)
        m = sample.B_meas
        H = np.array(cross_rows(b, G or _THETA_GAIN))          # on the attitude only
        return np.array((m[0] - b[0], m[1] - b[1], m[2] - b[2])), H, self.R, _ALL3


_ALL3 = np.arange(3)


class CssVector(MeasurementModel):
    """The paper's summed CSS vector (Eq. 25) less the albedo vector against the constellation's
    model h = k M(s_B) s_B (:mod:`fmus.estimators.css_model`), R = ``R_noise`` (3, 3) [A^2] (the
    photodiode noise in the vector) + c ``model_std``^2 I: what the albedo correction leaves per
    component [A], an error correlated with the time constant ``model_tau`` [s] (c =
    :func:`white_equivalent` at the step)."""

    gain_applied = True

    def __init__(self, n, constellation, R_noise, model_std=0.0, model_tau=0.0):
        self.n = n
        self.constellation = constellation
        self.R_noise, self.model_var, self.tau = R_noise, float(model_std) ** 2, float(model_tau)
        self.R, self.dt = R_noise + np.eye(3) * self.model_var, None

    def set_step(self, dt):
        if dt != self.dt:
            self.dt = dt
            self.R = self.R_noise + np.eye(3) * (white_equivalent(self.tau, dt) * self.model_var)

    def select(self, state, sample):
        return None if sample.vector is None or not sample.factor > 0.0 else np.arange(3)

    def measure(self, sample, idx):
        return np.array(sample.vector)

    def predict(self, state, sample, idx):
        s_B = mrp_rotate(state.sigma.tolist(), sample.s_N)
        return np.array(vector_and_jacobian(self.constellation, s_B, sample.factor)[0])

    def variance(self, state, sample, idx):
        return self.R

    def rows(self, state, sample, G=None):
        if self.select(state, sample) is None:
            return None
        s_B = mrp_rotate(state.sigma.tolist(), sample.s_N)
        h, M = vector_and_jacobian(self.constellation, s_B, sample.factor)
        y = sample.vector
        H = np.array(M) @ np.array(cross_rows(s_B, G or _THETA_GAIN))      # on the attitude
        return np.array((y[0] - h[0], y[1] - h[1], y[2] - h[2])), H, self.R, _ALL3


def sun_direction_std(P, s_B, G):
    """[rad] 1-sigma of the predicted sun direction in B: the attitude covariance seen across the
    sun line, sqrt(trace([s x] G P G^T [s x]^T)) for the attitude block ``P`` (3, 3) and the
    propagator's gain ``G`` (a rotation about the sun line does not move it)."""
    return _std_across(P, cross_rows(s_B, G))


def _std_across(P, rows):
    """sqrt(trace(A P A^T)) for the 3x3 covariance ``P`` and the rows ``A`` (nested list)."""
    (p00, p01, p02), (_, p11, p12), (_, _, p22) = P.tolist()
    total = 0.0
    for a, b, c in rows:
        total += (p00 * a * a + p11 * b * b + p22 * c * c
                  + 2.0 * (p01 * a * b + p02 * a * c + p12 * b * c))
    return math.sqrt(max(0.0, total))


def white_equivalent(tau, dt):
    """(1 + rho) / (1 - rho), rho = exp(-dt / tau): the factor by which an error correlated with
    the time constant ``tau`` [s] weighs more than white noise of the same variance when sampled
    every ``dt`` [s] (1 for tau = 0: white)."""
    if not tau > 0.0:
        return 1.0
    rho = math.exp(-dt / tau)
    return (1.0 + rho) / (1.0 - rho)


class Photodiodes(MeasurementModel):
    """Each lit photodiode's current less the albedo removed from it, z_i = I_i - a_i, against
    h_i = k g_i (n_i . s_B) + bias_i (Eq. 5, 7; g_i, n_i, bias_i from the ``photodiodes`` part),
    rows k g_i (n_i x s_B)^T on dtheta.

    Used: a finite, positive current whose predicted sun is inside the field of view by more than
    ``margin_sigmas`` times the predicted sun direction's 1-sigma (the current jumps from
    k g cos(fov) to 0 at the edge). R_i = noise^2 + c var_i, with var_i the removed albedo's
    variance: an estimator's posterior (``removed_var``) times ``var_scale`` (the ratio of that
    estimator's actual error to its variance, identified), its error correlated with the time
    constant ``albedo_var_tau`` [s], or without one (or with ``var_scale`` < 0)
    (albedo_rel_std a_i)^2, its error correlated with ``albedo_error_tau`` [s]; c = :func:`white_equivalent` of that time at the step: the
    error persists from step to step.
    """

    block = False
    gain_applied = True

    def __init__(self, n, constellation, photodiodes, noise_std, albedo_rel_std,
                 albedo_error_tau, albedo_var_tau=0.0, margin_sigmas=3.0, dark_rel_std=1.0,
                 dark_tau=0.0, var_scale=1.0):
        self.n = n
        self.fov = constellation.fov
        self.photodiodes = photodiodes
        self.noise_var = float(noise_std) ** 2
        self.albedo_rel_std = float(albedo_rel_std)
        self.tau, self.var_tau = float(albedo_error_tau), float(albedo_var_tau)
        self.dark_rel_std, self.dark_tau = float(dark_rel_std), float(dark_tau)
        self.var_scale = float(var_scale)              # < 0: the variance input is not used
        self.margin_sigmas = float(margin_sigmas)
        fov = constellation.fov
        self.uniform_fov = float(fov[0]) if np.all(fov == fov[0]) else None
        self.any_bias = bool(np.any(constellation.bias != 0.0))
        self.correlated = self.correlated_var = self.correlated_dark = 1.0
        self.dt = None

    def set_step(self, dt):
        """The white-noise equivalents of the albedo errors at the communication step ``dt``."""
        if dt != self.dt:
            self.dt = dt
            self.correlated = white_equivalent(self.tau, dt)
            self.correlated_var = white_equivalent(self.var_tau, dt)
            self.correlated_dark = white_equivalent(self.dark_tau, dt)

    def _edge(self, std):
        """cos of the field-of-view edge less the margin (``margin_sigmas`` times ``std`` [rad],
        the predicted sun direction's 1-sigma): a photodiode is used when n . s_B reaches it (a
        float when every photodiode has the same field of view, else (k,))."""
        margin = self.margin_sigmas * std
        if self.uniform_fov is not None:
            edge = math.cos(min(math.pi, max(0.0, self.uniform_fov - margin)))
            return edge if edge > 0.0 else 1e-300          # and n . s_B > 0
        return np.maximum(np.cos(np.clip(self.fov - margin, 0.0, math.pi)), 1e-300)

    def select(self, state, sample, G=None):
        if sample.currents is None or not sample.factor > 0.0 or self.photodiodes.has_bias:
            return None                  # (with dark rows: only the analytic rows, checked)
        s_B = mrp_rotate(state.sigma.tolist(), sample.s_N)
        _, normals, _ = self.photodiodes.values(state)
        c = normals @ np.array(s_B)
        std = sun_direction_std(state.P[:3, :3], s_B, G or _THETA_GAIN)
        return np.flatnonzero((sample.currents > 0.0) & (c >= self._edge(std)))

    def measure(self, sample, idx):
        return sample.net[idx]

    def predict(self, state, sample, idx):
        s_B = np.array(mrp_rotate(state.sigma.tolist(), sample.s_N))
        gain, normals, bias = self.photodiodes.values(state)
        return sample.factor * gain[idx] * (normals[idx] @ s_B) + bias[idx]

    def variance(self, state, sample, idx):
        if sample.removed_var is None or self.var_scale < 0.0:
            var = sample.removed[idx]
            var *= var
            var *= self.correlated * self.albedo_rel_std ** 2
        else:
            var = sample.removed_var[idx]
            var *= self.correlated_var * self.var_scale
        var += self.noise_var
        return var

    def rows(self, state, sample, G=None):
        """As the base, with the analytic rows; ``G`` (the propagator's gain) only decides the
        margin here (the predicted sun direction's uncertainty). A NaN current fails I > 0.
        With the photodiodes' bias among the states (calibration), the dark photodiodes too
        (:meth:`_dark_rows`), after the lit ones in the same rows."""
        if sample.currents is None:
            return None
        values = self.photodiodes.values(state)
        sun = lit = dark = None
        if sample.factor > 0.0:
            sun = self._sun(state, sample, G or _THETA_GAIN, values[1])
            lit = self._lit(sample, sun)
        if self.photodiodes.has_bias:
            dark = self._dark(sample, sun)
        nl = 0 if lit is None else lit.size
        nd = 0 if dark is None else dark.size
        if nl + nd == 0:
            return None
        # one H for both (the calibration's columns filled by the part)
        H = np.zeros((nl + nd, self.n)) if self.photodiodes.size else None
        if nd == 0:
            return self._lit_rows(state, sample, sun, values, lit, H)
        found = self._dark_rows(state, sample, values, dark, H[nl:])
        if nl == 0:
            return found[0], H, found[2], found[3]
        e, _, var, idx = self._lit_rows(state, sample, sun, values, lit, H[:nl])
        return (np.concatenate((e, found[0])), H, np.concatenate((var, found[2])),
                np.concatenate((idx, found[3])))

    def _sun(self, state, sample, G, normals):
        """(s_B, NZ, std): the predicted sun in B (3 floats), each photodiode's cosine n . s_B
        and its row n^T [s x] G on the propagator's coordinates from one product (NZ (k, 4)),
        and the predicted sun direction's 1-sigma [rad] (:func:`sun_direction_std`), which the
        lit and the dark rows share."""
        s1, s2, s3 = s_B = mrp_rotate(state.sigma.tolist(), sample.s_N)
        cr = cross_rows(s_B, G)
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = cr
        NZ = normals @ np.array(((s1, a0, a1, a2), (s2, b0, b1, b2), (s3, c0, c1, c2)))
        return s_B, NZ, _std_across(state.P[:3, :3], cr)

    def _lit(self, sample, sun):
        """Indices of the lit photodiodes used: a positive current, the predicted sun inside the
        field of view by the margin."""
        ok = sample.currents > 0.0
        ok &= sun[1][:, 0] >= self._edge(sun[2])
        return ok.nonzero()[0]

    def _lit_rows(self, state, sample, sun, values, idx, H=None):
        """(e, rows, R, idx) of the lit photodiodes ``idx``; with the photodiodes' own states
        (``H`` (m, n), zeros) the rows are ``H``, filled."""
        s_B, NZ, _ = sun
        gain, normals, bias = values
        used = NZ[idx]
        cosine = used[:, 0].copy() if H is not None else None
        kg = gain[idx]
        kg *= sample.factor
        used *= kg[:, None]                   # k g (n . s_B) and k g n^T [s x] G
        e = sample.net[idx]
        e -= used[:, 0]
        if self.photodiodes.has_bias or self.any_bias:
            e -= bias[idx]
        rows = used[:, 1:]
        if H is not None:
            H[:, :3] = rows
            self.photodiodes.fill(H, state, idx, kg, cosine, s_B)
            rows = H
        return e, rows, self.variance(state, sample, idx), idx

    def _dark(self, sample, sun):
        """Indices of the dark photodiodes used: finite readings, the predicted sun outside the
        field of view by the margin (all of them without a sun update, ``sun`` None)."""
        use = np.isfinite(sample.currents)
        use &= np.isfinite(sample.removed)
        if sun is not None:
            margin = self.margin_sigmas * sun[2]
            far = math.cos(min(self.uniform_fov + margin, math.pi)) \
                if self.uniform_fov is not None else np.cos(np.minimum(self.fov + margin, math.pi))
            use &= sun[1][:, 0] <= far
        return np.flatnonzero(use)

    def _dark_rows(self, state, sample, values, idx, H):
        """The photodiodes ``idx`` the sun does not reach (all of them in eclipse): a reading
        max(0, bias + (1 + ds) a + e) of the bias and the removed albedo a, its clipped mean,
        slope and variance, plus the removed albedo's (its estimator's, or (dark_rel_std a)^2
        correlated over ``dark_tau``: a model's error where the sun does not light the
        photodiode), on the calibration's columns only (of ``H``, zeros, filled)."""
        a = sample.removed[idx]
        ratio = self.photodiodes.gain_ratio(state)                 # 1 + ds, or None
        mu = values[2][idx]                                        # the bias
        mu += a if ratio is None else ratio[idx] * a
        mean, var, slope = clipped_gaussian(mu, math.sqrt(self.noise_var))
        self.photodiodes.fill_dark(H, state, idx, slope, a)
        if sample.removed_var is None or self.var_scale < 0.0:
            var += self.correlated_dark * np.square(self.dark_rel_std * a)
        else:
            var += (self.correlated_var * self.var_scale) * sample.removed_var[idx]
        return sample.currents[idx] - mean, H, var, idx


_THETA_GAIN = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
