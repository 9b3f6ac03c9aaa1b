"""The AR albedo estimators (paper Sec. IV, Eq. 28-39): one kernel
(:class:`fmus.estimators.ar_kernel.ArKernel`), two front-ends.

- :class:`AlbedoEstimatorCore` (``measurement = "vector"``, the paper's): the albedo measurement is
  z = y_css - y_sun(s_B), the measured CSS vector less the noise-free direct-sun vector predicted
  from the constellation at the attitude input; its three components are the channels. In
  ``mode = "model"`` the same Kalman filter is driven by an albedo model instead of the AR
  recursion (Fig. 16a): x_k^- = x_k-1 + (m_k - m_k-1), corrected by z.
- :class:`PhotodiodeAlbedoCore` (``measurement = "photodiodes"``, :mod:`fmus.estimators.ar_pd`).

Every constant is per second, so that the communication step can change: the process noise q
[A^2/s] (a variance per step of q dt), the RLS forgetting lam per second (lam^dt per step). The
attitude input may be old (a filter's estimate fed back around the loop): ``attitude_lag`` [s]
plus ``attitude_lag_steps`` steps, carried forward with the body rate before use.

There is no albedo measurement when the spacecraft cannot see sunlit ground (the cap it sees and
the sunlit hemisphere do not meet): the filters are then held and the estimate is zero. A NaN or
missing input skips the update, counted in ``skipped``.
"""

import math

import numpy as np

from ..common.attitude import mrp_advance, mrp_rotate
from ..common.errors import ConfigError
from ..common.state import Stateful
from .ar_kernel import ArKernel, check_lag, check_order, sees_sunlit_ground
from .ar_pd import PhotodiodeAlbedoCore
from .css_model import flux_factor, predicted_vector
from .readings import clipped_gaussian

MODES = ("ar", "model")


class AlbedoEstimatorCore(Stateful):
    """Albedo estimation for the three components of the CSS vector.

    ``AlbedoEstimatorCore(constellation, mode="ar", ar_order=2, rls_forgetting=1.0, q=1e-5, r=None,
    noise_std=0.02, attitude_lag=0.0, gamma0=0.1, rls_input="estimate", frame="inertial",
    attitude_lag_steps=0)``: ``q`` [A^2/s] process noise of each component; ``r`` [A^2]
    measurement noise (default: noise_std^2 sum_i n_i n_i^T, the photodiode noise in the vector);
    ``gamma0``: the RLS starts from phi = [1, 0 ..] (a random walk) with covariance gamma0 I, a
    prior that keeps stage 1 from shrinking phi towards 0 on noisy data; ``rls_input``: stage 1
    learns from stage 2's filtered values ("estimate") or from z ("measurement", Eq. 29
    literally); ``frame``: the components are filtered in N ("inertial"), where the albedo changes
    at the orbital rate, or in B ("body", the paper's wording), where the tumbling turns it
    quickly.
    """

    STATE = ("kernel", "previous_model", "skipped", "visible", "values")

    def __init__(self, constellation, mode="ar", ar_order=2, rls_forgetting=1.0, q=1e-5,
                 r=None, noise_std=0.02, attitude_lag=0.0, gamma0=0.1, rls_input="estimate",
                 frame="inertial", attitude_lag_steps=0):
        if mode not in MODES:
            raise ConfigError(f"mode={mode!r}: choose one of {', '.join(MODES)}")
        if rls_input not in ("measurement", "estimate"):
            raise ConfigError(f"rls_input={rls_input!r}: choose 'measurement' or 'estimate'")
        if frame not in ("body", "inertial"):
            raise ConfigError(f"ar_frame={frame!r}: choose 'body' (the paper) or 'inertial'")
        p = check_order(ar_order)
        if not (q > 0.0 and math.isfinite(q)):
            raise ConfigError(f"process noise q={q} A2/s must be > 0")
        if not (0.0 < rls_forgetting <= 1.0):
            raise ConfigError(f"rls_forgetting={rls_forgetting} must be in (0, 1]")
        self.lag, self.lag_steps = check_lag(attitude_lag, attitude_lag_steps)
        self.rls_input, self.frame, self.mode = rls_input, frame, mode
        self.constellation = constellation
        self.p = p if mode == "ar" else 1
        n = constellation.normals_B
        r_diag = noise_std ** 2 * np.einsum("ki,ki->i", n, n) if r is None else np.full(3, float(r))
        if not np.all(r_diag > 0):
            raise ConfigError("measurement noise r must be > 0 (set noise_std or r)")
        self.r = r_diag
        self.q_rate, self.lam_rate, self.gamma0 = float(q), float(rls_forgetting), float(gamma0)
        self.kernel = None
        self.previous_model = None
        self.skipped = 0
        self.visible = False
        self.values = {"albedo_meas_B": [0.0] * 3, "albedo_est_B": [0.0] * 3,
                       "y_corr_B": [0.0] * 3, "ar_phi_sum": [0.0] * 3, "skipped": [0.0],
                       "albedo_visible": [0.0]}

    def _kernel(self, dt):
        if self.kernel is None:
            phi0 = np.zeros(self.p)
            phi0[0] = 1.0
            self.kernel = ArKernel(self.p, 3, phi0, self.gamma0)
        self.kernel.lam = self.lam_rate ** dt
        return self.kernel

    def step(self, y_css_B, sigma_BN, sHat_N, shadow, sun_distance, r_BN_N,
             omega_B=(0.0, 0.0, 0.0), albedo_model_B=None, dt=1.0):
        """One sample after a step of ``dt`` [s]; returns ``self.values``."""
        out = self.values
        y = list(map(float, y_css_B))
        sigma, s_N = tuple(map(float, sigma_BN)), tuple(map(float, sHat_N))
        r_N, omega = tuple(map(float, r_BN_N)), tuple(map(float, omega_B))
        shadow, sun_distance = float(shadow), float(sun_distance)
        total = (sum(y) + sum(sigma) + sum(s_N) + shadow + sun_distance + sum(r_N) + sum(omega)
                 + (sum(albedo_model_B) if albedo_model_B is not None else 0.0))
        if not math.isfinite(total):
            self.skipped += 1
            out["skipped"] = [float(self.skipped)]
            out["y_corr_B"] = y
            return out
        lag = self.lag + self.lag_steps * dt
        if lag > 0.0:
            sigma = mrp_advance(sigma, omega, lag)
        h = predicted_vector(self.constellation, mrp_rotate(sigma, s_N),
                             flux_factor(shadow, sun_distance))
        z = [y[0] - h[0], y[1] - h[1], y[2] - h[2]]
        out["albedo_meas_B"] = z
        self.visible = sees_sunlit_ground(r_N, s_N)
        out["albedo_visible"] = [1.0 if self.visible else 0.0]
        kernel = self._kernel(dt)
        if not self.visible:
            kernel.stop()                 # nothing to estimate: the albedo is zero
            self.previous_model = None
            out["albedo_est_B"] = [0.0, 0.0, 0.0]
            out["y_corr_B"] = y
            out["skipped"] = [float(self.skipped)]
            return out
        inertial = self.frame == "inertial"
        back = (-sigma[0], -sigma[1], -sigma[2])
        if inertial:
            # the albedo reaches the spacecraft from below: in N it varies at the orbital rate,
            # in B at the tumbling rate; filter it in N ([NB] = [BN(-sigma)]), return it in B
            z = list(mrp_rotate(back, z))
        z = np.array(z)
        if self.mode == "ar":
            self._ar_stages(kernel, z, dt)
        else:
            m = [float(v) for v in albedo_model_B]
            self._model_driven(kernel, z, np.array(mrp_rotate(back, m) if inertial else m), dt)
        estimate = kernel.x[0].tolist()
        if inertial:
            estimate = mrp_rotate(sigma, estimate)
        out["albedo_est_B"] = list(estimate)
        out["y_corr_B"] = [y[0] - estimate[0], y[1] - estimate[1], y[2] - estimate[2]]
        out["ar_phi_sum"] = _add_rows(kernel.phi).tolist()
        out["skipped"] = [float(self.skipped)]
        return out

    def _restart(self, kernel, z):
        kernel.restart(z, np.eye(self.p)[:, :, None] * self.r[None, None, :])

    def _ar_stages(self, kernel, z, dt):
        """Stage 2 (Kalman filter on the companion form) with ``z``, then stage 1 (RLS)."""
        if not kernel.started:
            self._restart(kernel, z)
        else:
            kernel.predict(self.q_rate * dt)
            kernel.correct(z - kernel.x[0], 1.0, self.r)
        # stage 1 learns from the measurements (Eq. 29) or from stage 2's filtered values
        kernel.learn(z if self.rls_input == "measurement" else kernel.x[0].copy())

    def _model_driven(self, kernel, z, m, dt):
        """The KF driven by the model's albedo ``m`` (in the filter's frame), corrected by z."""
        if not kernel.started or self.previous_model is None:
            self._restart(kernel, z)
        else:
            kernel.shift(m - self.previous_model, self.q_rate * dt)
            kernel.correct(z - kernel.x[0], 1.0, self.r)
        self.previous_model = m


def _add_rows(a):
    return np.add.reduce(a, 0)

__all__ = ["AlbedoEstimatorCore", "PhotodiodeAlbedoCore", "clipped_gaussian",
           "sees_sunlit_ground", "MODES"]
