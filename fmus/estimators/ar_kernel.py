"""The two-stage AR estimator of the paper (Sec. IV, Eq. 28-39) for c channels at once: the one
kernel behind both front-ends (:class:`fmus.estimators.ar.AlbedoEstimatorCore` on the three
components of the summed CSS vector, :class:`fmus.estimators.ar.PhotodiodeAlbedoCore` on each
photodiode's current).

Each channel z is an AR(p) series, z_k = sum_{i=1..p} phi_i z_{k-i} + e_k (Eq. 28).

- Stage 1, recursive least squares for phi (Eq. 30-32, written as the standard RLS with an
  optional forgetting factor lam; lam = 1 is the paper's): with x = [z_{k-1} .. z_{k-p}],
  K = Gamma x / (lam + x^T Gamma x), phi <- phi + K (z_k - x^T phi), Gamma <- (Gamma - K x^T
  Gamma) / lam.
- Stage 2, a Kalman filter on the companion form X_k = [z_k .. z_{k-p+1}], X_k = F X_{k-1} + B U
  (Eq. 33-36) with process noise q on the first state, corrected by a scalar measurement of the
  first state per channel (Eq. 37-39): innovation e, slope H (1 for z itself; a clipped
  reading's slope, see :mod:`fmus.estimators.readings`), variance S = H^2 P_00 + R.

Arrays hold the channels along their last axis, so that every element of the small per-channel
matrices is one contiguous row of c values: ``phi`` (p, c), ``gamma`` (p, p, c), ``x`` (p, c),
``P`` (p, p, c), ``history`` (p, c). A step is a few dozen numpy operations on rows of c,
whatever p.
"""

import math

import numpy as np

from ..common.constants import R_EARTH_MEAN
from ..common.errors import ConfigError

_add = np.add.reduce                  # sum along an axis, without ndarray.sum's wrapper


class ArKernel:
    """``ArKernel(p, channels, phi0, gamma0, forgetting)``: ``phi0`` (p,) stage 1's start (and
    prior), ``gamma0`` its covariance scale, ``forgetting`` lam in (0, 1] per step."""

    def __init__(self, p, channels, phi0, gamma0, forgetting=1.0):
        if not (0.0 < forgetting <= 1.0):
            raise ConfigError(f"rls_forgetting={forgetting} must be in (0, 1]")
        self.p, self.c = int(p), int(channels)
        self.lam = float(forgetting)
        self.phi = np.repeat(np.asarray(phi0, dtype=float)[:, None], self.c, axis=1)
        self.gamma = np.repeat((np.eye(self.p) * float(gamma0))[:, :, None], self.c, axis=2)
        self.x = np.zeros((self.p, self.c))
        self.P = np.zeros((self.p, self.p, self.c))
        self.history = np.zeros((self.p, self.c))
        self.n_history = 0
        self.started = False

    def restart(self, x0, P0):
        """Stage 2 from the state ``x0`` (c,) (every lag the same) with the covariance ``P0``
        (p, p, c); the history is cleared (a new pass)."""
        self.x = np.repeat(np.asarray(x0, dtype=float)[None, :], self.p, axis=0)
        self.P = np.array(P0, dtype=float, copy=True)
        self.started = True

    def stop(self):
        """Nothing to estimate (no sunlit ground in view): wait for the next pass."""
        self.started = False
        self.n_history = 0

    def predict(self, q):
        """X^- = F X, P^- = F P F^T + B Q B^T for every channel, F the companion matrix of phi
        (first row phi, then the shift); ``q`` (scalar or (c,)) on the first state."""
        phi, x, P = self.phi, self.x, self.P
        first = _add(phi * x, 0)
        x[1:] = x[:-1]                                     # numpy copies overlapping slices
        x[0] = first
        FP = np.empty_like(P)                              # F P: rows phi^T P, P[0], .. P[p-2]
        FP[0] = _add(phi[:, None, :] * P, 0)
        FP[1:] = P[:-1]
        P = np.empty_like(FP)                              # (F P) F^T: the same on columns
        P[:, 0] = _add(FP * phi[None, :, :], 1)
        P[:, 1:] = FP[:, :-1]
        P[0, 0] += q
        self.P = P

    def shift(self, delta, q):
        """The model-driven prediction: ``delta`` (c,) added to the first state, q to its
        variance."""
        self.x[0] += delta
        self.P[0, 0] += q

    def correct(self, e, H, R, use=None):
        """Correct every channel with the innovation ``e`` (c,) of a measurement of its first
        state with slope ``H`` (c,) or 1 and variance ``R`` (c,) [where ``use``, a (c,) mask];
        returns S (c,), the innovations' variances."""
        PH = self.P[:, 0] * H                              # P H^T (p, c), a copy
        S = H * PH[0] + R
        K = PH * ((1.0 if use is None else use) / S)
        self.x += K * e
        self.P -= K[:, None, :] * PH[None, :, :]
        return S

    def learn(self, sample, use=None):
        """Stage 1 (RLS) with ``sample`` (c,) as z_k [where ``use``], from the history; then the
        history moves on by ``sample``."""
        if self.n_history >= self.p:
            h, G = self.history, self.gamma
            gx = _add(G * h[None, :, :], 1)              # Gamma x (p, c)
            K = gx * ((1.0 if use is None else use) / (self.lam + _add(h * gx, 0)))
            err = sample - _add(h * self.phi, 0)
            self.phi = self.phi + K * err
            G = G - K[:, None, :] * gx[None, :, :]
            if self.lam != 1.0:                            # forget only where learnt
                G = G * (1.0 / self.lam if use is None else np.where(use, 1.0 / self.lam, 1.0))
            self.gamma = G
        self.history[1:] = self.history[:-1]
        self.history[0] = sample
        self.n_history += 1


def damped_trend(p, tau, dt):
    """(p,) the AR prior of a series whose step changes are AR(1) with rho = exp(-dt / tau):
    z_k - z_k-1 = rho (z_k-1 - z_k-2) + e_k, phi = [1 + rho, -rho, 0 ..]; a random walk [1, 0 ..]
    for ``tau`` = 0 (p >= 2 for a trend)."""
    phi = np.zeros(p)
    phi[0] = 1.0
    if tau > 0.0:
        rho = np.exp(-dt / tau)
        phi[0], phi[1] = 1.0 + rho, -rho
    return phi


def sees_sunlit_ground(r_BN_N, sHat_N, radius=R_EARTH_MEAN):
    """True if the cap of the planet visible from ``r_BN_N`` [m] meets the sunlit hemisphere
    (the sun direction ``sHat_N`` is the same for the planet to this accuracy)."""
    x, y, z = r_BN_N
    rn = math.sqrt(x * x + y * y + z * z)
    if rn <= radius:
        return False
    s1, s2, s3 = sHat_N
    # the caps meet when the angle between them is below cap + 90 deg: cos(angle) > -sin(cap)
    return (x * s1 + y * s2 + z * s3) / rn > -math.sqrt(1.0 - (radius / rn) ** 2)


def check_order(ar_order):
    if isinstance(ar_order, bool) or int(ar_order) != ar_order or not 1 <= ar_order <= 20:
        raise ConfigError(f"ar_order={ar_order!r} must be an integer from 1 to 20")
    return int(ar_order)


def check_lag(attitude_lag, attitude_lag_steps):
    if not (attitude_lag >= 0.0 and math.isfinite(attitude_lag)):
        raise ConfigError(f"attitude_lag={attitude_lag} s must be >= 0")
    if isinstance(attitude_lag_steps, bool) or int(attitude_lag_steps) != attitude_lag_steps \
            or attitude_lag_steps < 0:
        raise ConfigError(f"attitude_lag_steps={attitude_lag_steps!r} must be an integer >= 0")
    return float(attitude_lag), int(attitude_lag_steps)
