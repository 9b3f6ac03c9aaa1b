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


def add_rows(rows, out):
    """``out`` = rows[0] + rows[1] + .. in that order (np.add.reduce's along a first axis), by
    products of contiguous rows: for two rows one call that costs less than the reduction."""
    if len(rows) == 1:
        out[...] = rows[0]
        return out
    np.add(rows[0], rows[1], out=out)
    for row in rows[2:]:
        out += row
    return out


class ArKernel:
    """``ArKernel(p, channels, phi0, gamma0, forgetting)``: ``phi0`` (p,) stage 1's start (and
    prior), ``gamma0`` its covariance scale, ``forgetting`` lam in (0, 1] per step.

    The state lives in two preallocated blocks, so that a step's products cover x and P (phi and
    Gamma) at once: ``stage2`` (p, 1 + p, c), row i = [x_i, P_i0 .. P_i,p-1], and ``stage1``
    (1 + p, p, c) = [phi; Gamma]; ``x``, ``P``, ``phi`` and ``gamma`` are views of them (changed
    in place, rebuilt when the kernel is copied or unpickled). Every sum is taken in the order of
    the plain formulas above, so that the numbers are those of one array per quantity."""

    _STATE = ("p", "c", "lam", "stage2", "stage1", "history", "n_history", "started")

    def __init__(self, p, channels, phi0, gamma0, forgetting=1.0):
        if not (0.0 < forgetting <= 1.0):
            raise ConfigError(f"rls_forgetting={forgetting} must be in (0, 1]")
        self.p, self.c = p, c = int(p), int(channels)
        self.lam = float(forgetting)
        self.stage2 = np.zeros((p, 1 + p, c))
        self.stage1 = np.zeros((1 + p, p, c))
        self.stage1[0] = np.asarray(phi0, dtype=float)[:, None]
        self.stage1[1:] = (np.eye(p) * float(gamma0))[:, :, None]
        self.history = np.zeros((p, c))
        self.n_history = 0
        self.started = False
        self._views()

    def __getstate__(self):
        return {name: getattr(self, name) for name in self._STATE}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._views()

    def _views(self):
        """The views of the state blocks, and the scratch rows a step writes (not state)."""
        p, c, s2, s1 = self.p, self.c, self.stage2, self.stage1
        self.x, self.P = s2[:, 0], s2[:, 1:]
        self.phi, self.gamma = s1[0], s1[1:]
        self._phi_rows = s1[0][:, None, :]               # phi_i beside row i of stage2
        self._prod2 = np.empty((p, 1 + p, c))
        self._prod2_rows = tuple(self._prod2)
        self._phi_lags = tuple(s1[0])
        self._row = row = np.empty((1 + p, c))           # [phi^T x, phi^T P]
        self._p00 = np.empty((p + 1, c))                 # (phi^T P)_j phi_j, then q
        self._p00_q = None
        self._p00_rows, self._row_P = self._p00[:-1], row[1:]
        self._P00, self._P_col0 = s2[0, 1], s2[:, 1]
        # the companion form's shift: (destination, source) pairs
        self._shift = ((s2[1:, 0], s2[:-1, 0]), (s2[1:, 2:], s2[:-1, 1:-1]),
                       (s2[0, 2:], row[1:p]), (s2[1:, 1], row[1:p]), (s2[0, 0], row[0]))
        self.minus_e = np.empty((1 + p, c))              # [-e, P H^T] of a correction
        self._ph = self.minus_e[1:]
        self._gain = np.empty((p, c))
        self._gain_rows = self._gain[:, None, :]
        self._S = np.empty(c)
        self._scratch = np.empty(c)
        self._prod1 = np.empty((1 + p, p, c))
        self._w = np.empty((1 + p, c))                   # [phi . h, Gamma h]
        self._gx, self._gx_cols = self._w[1:], self._w[1:][None, :, :]
        self._den = np.empty((p + 1, c))                 # h_i (Gamma h)_i, then lam
        self._den_rows = self._den[:-1]
        self._den_lam = None
        self._k_err = np.empty((p, c))
        self._outer1 = np.empty((p, p, c))
        self._history_shift = (self.history[1:], self.history[:-1])
        # per-lag rows (contiguous: a product of two rows costs less than a broadcast one)
        self._x_rows = tuple(s2[i, 0] for i in range(p))
        self._zero = np.zeros(c)
        self._ph_rows = tuple(zip(self._P_col0, self._ph, self._gain))
        self._gx_rows = tuple(zip(self._gx, self._gain, self._k_err))

    def restart(self, x0, P0):
        """Stage 2 from the state ``x0`` (c,) (every lag the same) with the covariance ``P0``
        (p, p, c); the history is cleared (a new pass)."""
        self.x[...] = np.asarray(x0, dtype=float)[None, :]
        self.P[...] = P0
        self.started = True

    def stop(self):
        """Nothing to estimate (no sunlit ground in view): wait for the next pass."""
        self.started = False
        self.n_history = 0

    def predict(self, q):
        """X^- = F X, P^- = F P F^T + B Q B^T for every channel, F the companion matrix of phi
        (first row phi, then the shift); ``q`` (scalar or (c,)) on the first state. With F P's
        rows phi^T P, P_0 .. P_p-2: P^-_00 = phi^T P phi + q, P^-_0j = P^-_j0 = (phi^T P)_j-1,
        P^-_ij = P_i-1,j-1 (P symmetric)."""
        row, p00 = self._row, self._p00
        np.multiply(self._phi_rows, self.stage2, out=self._prod2)
        add_rows(self._prod2_rows, row)                  # phi^T x, phi^T P
        if type(q) is not float or q != self._p00_q:
            p00[-1] = q
            self._p00_q = q
        np.multiply(self._row_P, self.phi, out=self._p00_rows)
        for to, source in self._shift:                   # (numpy copies overlapping slices)
            to[...] = source
        _add(p00, 0, out=self._P00)                   # (phi^T P phi) + q

    def phi_sums(self, out):
        """``out`` (c,) = each channel's sum of its AR parameters."""
        return add_rows(self._phi_lags, out)

    def clamp(self):
        """Every state at or above 0 (an albedo current cannot be negative)."""
        for x_i in self._x_rows:
            np.maximum(x_i, self._zero, out=x_i)

    def shift(self, delta, q):
        """The model-driven prediction: ``delta`` (c,) added to the first state, q to its
        variance."""
        self.x[0] += delta
        self.P[0, 0] += q

    def correct(self, e, H, R, use=None):
        """Correct every channel with the innovation ``e`` (c,) of a measurement of its first
        state with slope ``H`` (c,) or 1 and variance ``R`` (c,) [where ``use``, a (c,) mask];
        returns S (c,), the innovations' variances."""
        np.negative(e, out=self.minus_e[0])
        return self.correct_minus_e(H, R, use)

    def correct_minus_e(self, H, R, use=None):
        """:meth:`correct` with minus the innovation already in ``minus_e[0]``: K = P H^T / S,
        x -= K (-e), P -= K (P H^T)^T in one product on the stage-2 block."""
        S, g = self._S, self._scratch
        for P_i0, ph_i, _ in self._ph_rows:              # P H^T (p, c)
            np.multiply(P_i0, H, out=ph_i)
        np.multiply(self._ph[0], H, out=S)
        S += R
        np.divide(1.0 if use is None else use, S, out=g)
        for _, ph_i, K_i in self._ph_rows:               # K = P H^T / S
            np.multiply(ph_i, g, out=K_i)
        np.multiply(self._gain_rows, self.minus_e, out=self._prod2)
        self.stage2 -= self._prod2
        return S

    def learn(self, sample, use=None):
        """Stage 1 (RLS) with ``sample`` (c,) as z_k [where ``use``], from the history; then the
        history moves on by ``sample``."""
        if self.n_history >= self.p:
            h, w, den = self.history, self._w, self._den
            np.multiply(self.stage1, h, out=self._prod1)  # [phi_j h_j; Gamma_ij h_j]
            _add(self._prod1, 1, out=w)                   # phi . h, Gamma h (p, c)
            gx = self._gx
            if self.lam != self._den_lam:
                den[-1] = self._den_lam = self.lam
            np.multiply(h, gx, out=self._den_rows)
            s = self._scratch
            _add(den, 0, out=s)                           # x^T Gamma x + lam
            np.divide(1.0 if use is None else use, s, out=s)
            for gx_i, K_i, _ in self._gx_rows:
                np.multiply(gx_i, s, out=K_i)
            np.subtract(sample, w[0], out=s)              # the prediction error
            for _, K_i, step_i in self._gx_rows:
                np.multiply(K_i, s, out=step_i)
            self.phi += self._k_err
            np.multiply(self._gain_rows, self._gx_cols, out=self._outer1)   # K gx^T
            self.gamma -= self._outer1
            if self.lam != 1.0:                            # forget only where learnt
                self.gamma *= (1.0 / self.lam if use is None
                               else np.where(use, 1.0 / self.lam, 1.0))
        to, source = self._history_shift
        to[...] = source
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
