"""The two-stage AR albedo estimator run on each photodiode's current (the photodiode front-end of
:class:`fmus.estimators.ar_kernel.ArKernel`; the paper's vector front-end is in
:mod:`fmus.estimators.ar`).

The albedo measurement of photodiode i is z_i = I_i - bias_i - k g_i (n_i . s_B), its current
less the direct sun predicted at the attitude input. Each z_i is an AR(p) series (Eq. 28): stage 1
(RLS) learns its parameters from stage 2's estimates, stage 2 (Kalman filter on the companion
form, Eq. 33-39) estimates it.

The prior (stage 1's start, p >= 2): the albedo current on a tumbling photodiode is smooth, its
rate of change an Ornstein-Uhlenbeck process with the time constant ``trend_tau`` [s] and the
stationary 1-sigma ``rate_std`` [A/s]. At a step dt the step changes are AR(1) with
rho = exp(-dt / tau): phi = [1 + rho, -rho], with the process noise q = (rate_std dt)^2 (1 - rho^2)
[A^2] per step (:func:`fmus.estimators.ar_kernel.damped_trend`); ``trend_tau`` = 0 is a random
walk of the step changes' variance (rate_std dt)^2. The defaults' derivation: docs/photodiodes.md.

The attitude input may be uncertain (an attitude filter's estimate fed back): with its covariance
``P_sigma`` (the filter's diagonal of the MRP covariance, 1-sigma angle
theta = 4 sqrt(max P) / (1 + |sigma|^2)), a lit photodiode's z_i also carries the attitude error
times the cosine law's slope k g_i sin(angle to the sun), whose variance is added to its R; a sun
direction within max(3 theta, ``edge_margin_deg``) of a photodiode's field-of-view edge leaves it
uncorrected for the step (the current jumps there). A calibration (:meth:`calibrate`) may come
with the 1-sigma of each normal's direction, theta_n,i: the angle between the sun and the normal
then errs by both, and theta_i = sqrt(theta^2 + theta_n,i^2) takes theta's place for that
photodiode (in its R and its edge margin). With the calibration's 1-sigmas of the scale and the
bias as well, a lit photodiode's z_i carries the calibration's remaining error,
b_err + k g_i (n_i . s_B) ds_err + k g_i sin(angle) n_err, whose variance is added to its R
(and the bias's to every photodiode's); without them a calibrated estimator corrects only the
photodiodes it predicts dark (:meth:`calibrate`). A dark photodiode reads max(0, a + e),
e ~ N(0, noise_std^2), whose mean is not a (``clipped``): the update uses that clipped Gaussian's
mean, slope and variance (an extended Kalman update). The states are kept at or above 0.

Outputs: ``I_albedo_est`` (k,) [A]; ``I_albedo_var`` (k,) [A^2] the posterior variance of each
(0 where no sunlit ground is in view: the albedo is then 0); ``I_albedo_pred`` (k,) [A]
and ``I_albedo_pred_var`` (k,) [A^2] the estimate predicted before this step's reading and its
variance (independent of that reading's noise, for a filter that uses the same reading; 0 and
the prior's variance at the first step of a pass); ``albedo_est_B`` = sum_i n_i
I_albedo_est_i, ``albedo_meas_B`` = sum_i n_i z_i, ``y_corr_B`` = y_css - albedo_est_B; ``ar_phi_sum``:
(mean, min, max) over the photodiodes of the sum of each one's AR parameters; ``updated``:
photodiodes corrected in this step.
"""

import math

import numpy as np

from ..common.attitude import mrp_advance, mrp_rotate
from ..common.errors import ConfigError
from ..common.state import Stateful
from .ar_kernel import ArKernel, check_lag, check_order, damped_trend, sees_sunlit_ground
from .css_model import flux_factor
from .readings import ClippedWork, clipped_gaussian

_add = np.add.reduce


class PhotodiodeAlbedoCore(Stateful):
    """``PhotodiodeAlbedoCore(constellation, ar_order=2, rls_forgetting=1.0, trend_tau=17.5,
    rate_std=1.40e-3, noise_std=0.02, attitude_lag=0.0, attitude_lag_steps=0, gamma0=0.1,
    edge_margin_deg=0.0, clipped=True, likelihood=False)``; see the module docstring.
    ``likelihood``: keep the sum over the corrections of e^2 / S + ln S (twice the negative
    log-likelihood of the readings, up to a constant: examples/identify_ar_prior.py)."""

    STATE = ("kernel", "skipped", "visible", "neg_log_likelihood", "values")

    def __init__(self, constellation, ar_order=2, rls_forgetting=1.0, trend_tau=17.5,
                 rate_std=1.40e-3, noise_std=0.02, attitude_lag=0.0, attitude_lag_steps=0,
                 gamma0=0.1, edge_margin_deg=0.0, clipped=True, likelihood=False):
        p = check_order(ar_order)
        for name, value in (("rate_std", rate_std), ("noise_std", noise_std)):
            if not (value > 0.0 and math.isfinite(value)):
                raise ConfigError(f"{name}={value} must be > 0")
        if not (trend_tau >= 0.0 and math.isfinite(trend_tau)):
            raise ConfigError(f"trend_tau={trend_tau} s must be >= 0 (0: no trend)")
        if p == 1 and trend_tau > 0.0:
            raise ConfigError(f"ar_order=1 cannot hold the damped-trend prior (trend_tau="
                              f"{trend_tau} s): set trend_tau=0 (a random walk) or ar_order >= 2")
        if not (0.0 < rls_forgetting <= 1.0):
            raise ConfigError(f"rls_forgetting={rls_forgetting} must be in (0, 1]")
        if not (0.0 <= edge_margin_deg < 90.0):
            raise ConfigError(f"edge_margin_deg={edge_margin_deg} must be in [0, 90)")
        self.lag, self.lag_steps = check_lag(attitude_lag, attitude_lag_steps)
        self.constellation = constellation
        k = self.k = len(constellation)
        self.p = p
        self.noise_std = float(noise_std)
        self.tau, self.rate_std = float(trend_tau), float(rate_std)
        self.lam_rate, self.gamma0 = float(rls_forgetting), float(gamma0)
        self.clipped = bool(clipped)
        self.edge_margin = math.radians(edge_margin_deg)
        self.normals = self.normals0 = constellation.normals_B
        self.cos_fov, self.fov = constellation.cos_fov, constellation.fov
        self.gain = constellation.i_max * constellation.scale        # g [A]
        self.gain2 = self.gain * self.gain
        self.bias = constellation.bias
        self.has_bias = bool(np.any(self.bias != 0.0))
        self.normal_var = None                   # (k,) [rad^2] of a calibration's normals
        self.cal_var = None                      # (k,) [A^2], [1] its bias's and scale's
        self.cos_fov_seen = np.maximum(self.cos_fov, 1e-300)   # n . s > 0 and >= cos fov
        fov = constellation.fov
        self.uniform_fov = float(fov[0]) if np.all(fov == fov[0]) else None
        self._all = np.ones(k, dtype=bool)
        self.kernel = None
        self.dark_only = False
        self.dt = None
        self.skipped = 0
        self.visible = False
        self.likelihood = bool(likelihood)
        self.neg_log_likelihood = 0.0
        self._rows = np.zeros((3, k))            # z, estimate and I, projected together
        self._scratch()
        self.values = {"I_albedo_est": [0.0] * k, "I_albedo_var": [0.0] * k,
                       "I_albedo_pred": [0.0] * k, "I_albedo_pred_var": [0.0] * k,
                       "albedo_meas_B": [0.0] * 3, "albedo_est_B": [0.0] * 3,
                       "y_corr_B": [0.0] * 3, "ar_phi_sum": [0.0] * 3, "skipped": [0.0],
                       "albedo_visible": [0.0], "updated": [0.0]}

    def _scratch(self):
        """The rows a step overwrites (not state): its measurements, the clipped readings'
        moments, the projections."""
        k = self.k
        self._work = ClippedWork(self.noise_std, k)
        self._s_B, self._proj = np.empty(3), np.empty((3, 3))
        self._c, self._lit_c, self._direct = np.empty(k), np.empty(k), np.empty(k)
        self._extra, self._tmp, self._mu = np.empty(k), np.empty(k), np.empty(k)
        self._lit, self._away, self._away2 = (np.empty(k, dtype=bool) for _ in range(3))
        self._zero = np.zeros(k)
        self._z_row, self._estimate_row, self._I_row = self._rows

    def calibrate(self, scale, bias, normals, normal_std=None, scale_std=None, bias_std=None):
        """Use a calibration of the photodiodes (an attitude filter's estimates: scale factors
        (k,), biases (k,) [A], unit normals (k x 3, row-major)) from now on in the measurement
        z_i = I_i - bias_i - k g_i (n_i . s_B); NaN or missing values leave the constellation
        file's. ``normal_std`` (k,) [rad]: the 1-sigma of each normal's direction (the filter's
        ``css_normal_std``; None, NaN or missing: 0, the normals taken as exact), which widens
        that photodiode's field-of-view edge margin with the attitude's (module docstring). The
        sum ``albedo_est_B`` keeps the file's normals (as the onboard vector).

        Why the normal's sigma counts: a photodiode the estimated normal and attitude put just
        outside its field of view, while the true ones put it just inside, reads the whole
        direct current (about k g cos(fov) = 0.5 A at a 60-deg edge); corrected as dark, its
        albedo estimate jumps by that much and stage 1 learns the jump.

        ``scale_std`` (k,) [1] and ``bias_std`` (k,) [A] (the filter's ``css_scale_std`` and
        ``css_bias_std``): with both, every photodiode is corrected, a lit one with the
        calibration's remaining error in its R (module docstring), so that the AR follows the
        albedo the sun-lit photodiodes see (which the filter reading them removes). Without
        them (None, NaN or missing) only the photodiodes the sun does not light are corrected:
        on a lit one whatever the calibration has not yet found of the direct current, of
        unknown size, would be taken for albedo and handed back to the filter that calibrates
        it."""
        self.dark_only = True
        c = self.constellation
        scale, bias = np.asarray(scale, dtype=float), np.asarray(bias, dtype=float)
        normals = np.asarray(normals, dtype=float).reshape(-1, 3)
        if not (np.all(np.isfinite(scale)) and np.all(np.isfinite(bias))
                and np.all(np.isfinite(normals))) or normals.shape[0] != self.k:
            scale, bias, normals = c.scale, c.bias, c.normals_B
        self.normal_var = self._variance(normal_std)
        self.cal_var = None
        s_var, b_var = self._variance(scale_std), self._variance(bias_std)
        if s_var is not None and b_var is not None:
            self.dark_only = False
            self.cal_var = (b_var, s_var / (scale * scale))    # [A^2], relative [1]
        self.gain = c.i_max * scale
        self.gain2 = self.gain * self.gain
        self.bias = bias
        self.has_bias = bool(np.any(bias != 0.0))
        self.normals = normals

    def _variance(self, std):
        """(k,) the squares of the 1-sigmas ``std``, or None (none given, NaN, all 0)."""
        if std is None:
            return None
        std = np.asarray(std, dtype=float)
        if std.shape != (self.k,) or not np.all(np.isfinite(std)) or not np.any(std != 0.0):
            return None
        return std * std

    def _at_step(self, dt):
        """The kernel (made at the first step, when the step is known) and the per-step
        constants of ``dt`` [s]."""
        if self.kernel is None:
            self.kernel = ArKernel(self.p, self.k, damped_trend(self.p, self.tau, dt),
                                   self.gamma0, self.lam_rate ** dt)
        if dt != self.dt:                   # the constants of this step (not state: derived)
            self.dt = dt
            rho = math.exp(-dt / self.tau) if self.tau > 0.0 else 0.0
            step_var = (self.rate_std * dt) ** 2
            self.q = step_var * (1.0 - rho * rho)
            # stage 2's start: every past value the first reading, differing from it by the
            # trend's step changes
            lags = np.arange(self.p)
            P0 = self.noise_std ** 2 + step_var * np.minimum.outer(lags, lags)
            self._P0 = np.repeat(P0[:, :, None], self.k, axis=2)
        return self.kernel

    def _measurements(self, I, finite, sigma, s_N, factor, P_sigma):
        """(z, direct, use, extra) for the currents ``I`` at the attitude ``sigma`` whose MRP
        covariance diagonal is ``P_sigma``: z = I - bias - direct, the direct-sun currents, the
        photodiodes to correct (``finite`` and away from their field-of-view edge) and the
        variance the attitude's and the normals' errors add to each [A^2] (None with an exact
        attitude and exact normals)."""
        ss = sigma[0] * sigma[0] + sigma[1] * sigma[1] + sigma[2] * sigma[2]
        p_max = max(P_sigma)
        theta = 4.0 * math.sqrt(p_max) / (1.0 + ss) if p_max > 0.0 else 0.0
        s_B = self._s_B
        s_B[0], s_B[1], s_B[2] = mrp_rotate(sigma, s_N)
        c = np.dot(self.normals, s_B, out=self._c)
        lit = np.greater_equal(c, self.cos_fov_seen, out=self._lit)   # the sun in the FOV
        lit_c = np.multiply(c, lit, out=self._lit_c)
        direct = np.multiply(self.gain, factor, out=self._direct)
        direct *= lit_c
        use = finite
        angle_var = theta * theta                        # [rad^2], or (k,) with the normals'
        margin = max(3.0 * theta, self.edge_margin)
        if self.normal_var is not None:                  # each photodiode its own margin
            angle_var = angle_var + self.normal_var
            margin = np.maximum(3.0 * np.sqrt(angle_var), self.edge_margin)
            away = np.abs(np.arccos(np.minimum(c, 1.0)) - self.fov) >= margin
            use = away if finite is None else finite & away
        elif margin > 0.0:
            if self.uniform_fov is not None:             # away from the edge by the margin
                fov = self.uniform_fov
                away = np.less_equal(c, math.cos(min(math.pi, fov + margin)), out=self._away)
                if fov - margin >= 0.0:
                    away |= np.greater_equal(c, math.cos(fov - margin), out=self._away2)
            else:
                away = np.abs(np.arccos(np.minimum(c, 1.0)) - self.fov) >= margin
            use = away if finite is None else finite & away
        elif use is None:
            use = self._all
        extra = None
        if theta or self.normal_var is not None:   # (k g sin(angle) theta_i)^2, lit ones
            extra = np.multiply(self.gain2, factor * factor * angle_var, out=self._extra)
            sin2 = np.multiply(lit_c, c, out=self._tmp)
            extra *= np.subtract(lit, sin2, out=sin2)
        if self.cal_var is not None:    # the bias's on all, (k g cos ds_err)^2 on the lit
            b_var, s_rel_var = self.cal_var
            extra = (b_var if extra is None else extra + b_var) + direct * direct * s_rel_var
        z = np.subtract(I, direct, out=self._z_row)
        if self.has_bias:
            z -= self.bias
        return z, direct, use, extra

    def _correct(self, kernel, I, z, direct, use, extra):
        """Stage 2's correction where ``use``; returns how many photodiodes were corrected."""
        std, minus_e = self.noise_std, kernel.minus_e[0]
        if self.clipped:
            mu = self._mu
            if self.has_bias:
                np.add(kernel.x[0], self.bias, out=mu)
                mu += direct
            else:
                np.add(kernel.x[0], direct, out=mu)
            mean, var, H = clipped_gaussian(mu, std, self._work)
            np.subtract(mean, I, out=minus_e)            # minus the innovation
            if extra is not None:
                var += extra
        else:
            np.subtract(kernel.x[0], z, out=minus_e)
            var, H = std * std if extra is None else std * std + extra, 1.0
        S = kernel.correct_minus_e(H, var, use)
        count = int(np.count_nonzero(use))
        if count and self.likelihood:
            self.neg_log_likelihood += float(np.dot(use, minus_e * minus_e / S + np.log(S)))
        return count

    def step(self, currents, sigma_BN, sHat_N, shadow, sun_distance, r_BN_N,
             omega_B=(0.0, 0.0, 0.0), P_sigma=(0.0, 0.0, 0.0), dt=1.0):
        """One sample of the ``currents`` [A] (k,) after a step of ``dt`` [s], at the attitude
        ``sigma_BN`` whose MRP covariance diagonal is ``P_sigma``; returns ``self.values``."""
        out = self.values
        sigma, s_N = tuple(map(float, sigma_BN)), tuple(map(float, sHat_N))
        r_N, omega = tuple(map(float, r_BN_N)), tuple(map(float, omega_B))
        shadow, sun_distance = float(shadow), float(sun_distance)
        if not (math.isfinite(sum(sigma) + sum(s_N) + shadow + sun_distance + sum(r_N)
                              + sum(omega)) and sun_distance > 0.0):
            self.skipped += 1               # no attitude or geometry: hold everything
            out["skipped"] = [float(self.skipped)]
            return out
        kernel = self._at_step(float(dt))
        I = self._I_row
        I[...] = currents
        any_nan = not math.isfinite(float(_add(I)))
        if any_nan:
            nan = ~np.isfinite(I)
            self.skipped += int(nan.sum())  # a NaN current skips that photodiode alone
            I[nan] = 0.0                    # (its reading is not used; 0 keeps the rows finite)
        lag = self.lag + self.lag_steps * self.dt
        if lag > 0.0:
            sigma = mrp_advance(sigma, omega, lag)
        z, direct, use, extra = self._measurements(I, ~nan if any_nan else None, sigma, s_N,
                                                   flux_factor(shadow, sun_distance), P_sigma)
        if self.dark_only:
            use = use & (direct <= 0.0)
        self.visible = sees_sunlit_ground(r_N, s_N)
        count = 0
        if not self.visible:
            kernel.stop()                   # nothing to estimate: the albedo is zero
            estimate = variance = self._zero
            self._publish_prediction(estimate, variance)
        else:
            if not kernel.started:
                kernel.restart(z * use, self._P0)
                # a new pass: nothing predicted yet, the prior's variance
                self._publish_prediction(self._zero, self._P0[0, 0])
            else:
                kernel.predict(self.q)
                self._publish_prediction(np.maximum(kernel.x[0], self._zero, out=self._tmp),
                                         kernel.P[0, 0])
            count = self._correct(kernel, I, z, direct, use, extra)
            kernel.clamp()                  # an albedo current cannot be negative
            kernel.learn(kernel.x[0], use)
            estimate, variance = kernel.x[0], kernel.P[0, 0]
        if any_nan:
            z = np.where(nan, 0.0, z)
        self._publish(z, estimate, variance, I, count)
        return out

    def _publish_prediction(self, predicted, variance):
        """The estimate before this step's reading and its variance, as lists (taken now: the
        correction changes the kernel's arrays in place)."""
        self.values["I_albedo_pred"] = predicted.tolist()
        self.values["I_albedo_pred_var"] = variance.tolist()

    def _publish(self, z, estimate, variance, I, count):
        out = self.values
        rows = self._rows                  # I and (most often) z are there already
        if z is not self._z_row:
            self._z_row[...] = z
        self._estimate_row[...] = estimate
        (m1, m2, m3), (e1, e2, e3), (y1, y2, y3) = np.dot(rows, self.normals0,
                                                          out=self._proj).tolist()
        out["I_albedo_est"] = estimate.tolist()
        out["I_albedo_var"] = variance.tolist()
        out["albedo_meas_B"] = [m1, m2, m3]
        out["albedo_est_B"] = [e1, e2, e3]
        out["y_corr_B"] = [y1 - e1, y2 - e2, y3 - e3]
        sums = self.kernel.phi_sums(self._tmp).tolist()
        out["ar_phi_sum"] = [sum(sums) / len(sums), min(sums), max(sums)]
        out["skipped"] = [float(self.skipped)]
        out["albedo_visible"] = [1.0 if self.visible else 0.0]
        out["updated"] = [float(count)]
