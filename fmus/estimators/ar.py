"""The two-stage AR albedo estimator (paper Sec. IV, Eq. 28-39) and model-driven albedo filtering.

The albedo measurement is z = y_css - y_sun(s_B), the measured CSS vector less the noise-free
direct-sun vector predicted from the constellation for the sun direction in B (the attitude input
rotates sHat_N into B). Each of its three components is modelled as an AR(p) process

    z_k = sum_{i=1..p} phi_i z_{k-i} + e_k                                        (Eq. 28)

Stage 1 estimates phi by recursive least squares. The paper's Eq. 30-32 are RLS with
Gamma_k = (Z^T Z)^-1 kept recursively; we write it as the standard RLS with the covariance update
and an optional forgetting factor lam (lam = 1 is Eq. 30-32 exactly):

    K     = Gamma x / (lam + x^T Gamma x)          x = [z_{k-1} .. z_{k-p}]
    phi  <- phi + K (z_k - x^T phi)                                               (Eq. 30, 31)
    Gamma <- (Gamma - K x^T Gamma) / lam                                          (Eq. 32)

Stage 2 is a Kalman filter on the companion form X_k = [z_k .. z_{k-p+1}], X_k = F X_{k-1} + B U,
Z_k = H X_k + V (Eq. 33-36), with the innovation, its covariance and the gain of Eq. 37-39. The
albedo estimate is the first state, H X.

In "model" mode the same Kalman filter is driven by an albedo model instead of the AR recursion
(the paper's Fig. 16a): the state is the albedo component, predicted by the model's change over
the step, x_k^- = x_{k-1} + (m_k - m_{k-1}), and corrected by z.

There is no albedo measurement when the spacecraft cannot see sunlit ground (the cap it sees
and the sunlit hemisphere do not meet): the filters are then held and the estimate is zero. A
NaN or missing input skips the update, counted in ``skipped``.
"""

import math

import numpy as np
from scipy.special import ndtr as _ndtr

from ..common.attitude import mrp_advance, mrp_rotate
from ..common.constants import R_EARTH_MEAN
from ..common.errors import ConfigError
from ..common.state import Stateful
from ..css_albedo.constellation import in_field_of_view
from .css_model import flux_factor, predicted_vector

MODES = ("ar", "model")


# --- order selection --------------------------------------------------------------------------
def ar_fit(z, p):
    """Least-squares AR(p) fit of the series ``z`` (n,): (phi (p,), residual variance)."""
    z = np.asarray(z, dtype=float)
    if z.size <= 2 * p:
        raise ValueError(f"an AR({p}) fit needs more than {2 * p} samples, got {z.size}")
    x = np.column_stack([z[p - i - 1:z.size - i - 1] for i in range(p)])
    target = z[p:]
    phi, *_ = np.linalg.lstsq(x, target, rcond=None)
    residual = target - x @ phi
    return phi, float(residual @ residual / residual.size)


def aic_order(z, p_max=8):
    """AR order 1..p_max minimising Akaike's criterion n ln(sigma_p^2) + 2 p over the series ``z``
    (each order fitted on the same samples, the last n - p_max)."""
    z = np.asarray(z, dtype=float)
    best, best_aic = 1, math.inf
    n = z.size - p_max
    for p in range(1, p_max + 1):
        _, var = ar_fit(z[p_max - p:], p)
        aic = n * math.log(max(var, 1e-300)) + 2 * p
        if aic < best_aic:
            best, best_aic = p, aic
    return best


# --- the two stages, for the three components at once ------------------------------------------
# Plain Python floats: for p of a few and three components this is several times faster than
# numpy, whose per-call cost dominates arrays this small. ``phi``, ``x`` and ``P`` read as arrays.
class RecursiveLeastSquares:
    """RLS estimates of AR(p) parameters (stage 1) for c independent series at once.

    ``phi`` (c, p) starts at [1, 0, ...] (a random walk); ``gamma`` (c, p, p) at gamma0 I.
    """

    def __init__(self, p, forgetting=1.0, gamma0=1e3, components=3):
        if not (0.0 < forgetting <= 1.0):
            raise ConfigError(f"rls_forgetting={forgetting} must be in (0, 1]")
        self.p = p
        self.lam = float(forgetting)
        self._phi = [[1.0] + [0.0] * (p - 1) for _ in range(components)]
        self._gamma = [[[gamma0 if i == j else 0.0 for j in range(p)] for i in range(p)]
                       for _ in range(components)]

    @property
    def phi(self):
        return np.array(self._phi)

    @property
    def gamma(self):
        return np.array(self._gamma)

    def update(self, x, z):
        """Measurements ``z`` (c,) with regressors ``x`` (c, p) = [z_{k-1} .. z_{k-p}]."""
        p, lam = self.p, self.lam
        if p == 2:                                # the default order, written out
            for c, (xc, zc) in enumerate(zip(x, z)):
                x0, x1 = float(xc[0]), float(xc[1])
                (g00, g01), (g10, g11) = self._gamma[c]
                phi = self._phi[c]
                a, b = g00 * x0 + g01 * x1, g10 * x0 + g11 * x1
                denom = lam + x0 * a + x1 * b
                k0, k1 = a / denom, b / denom
                err = float(zc) - x0 * phi[0] - x1 * phi[1]
                phi[0] += k0 * err
                phi[1] += k1 * err
                self._gamma[c] = [[(g00 - k0 * a) / lam, (g01 - k0 * b) / lam],
                                  [(g10 - k1 * a) / lam, (g11 - k1 * b) / lam]]
            return
        for c, (xc, zc) in enumerate(zip(x, z)):
            xc = [float(v) for v in xc]
            g, phi = self._gamma[c], self._phi[c]
            gx = [sum(g[i][j] * xc[j] for j in range(p)) for i in range(p)]
            denom = lam + sum(xc[i] * gx[i] for i in range(p))
            gain = [v / denom for v in gx]
            err = float(zc) - sum(xc[i] * phi[i] for i in range(p))
            for i in range(p):
                phi[i] += gain[i] * err
                row = g[i]
                for j in range(p):
                    row[j] = (row[j] - gain[i] * gx[j]) / lam


class CompanionKalman:
    """Kalman filters on the companion-form AR state (stage 2, Eq. 33-39), c of them at once.

    ``x`` (c, p) = [z_k .. z_{k-p+1}]; ``P`` (c, p, p); process noise ``q`` on the first state
    (B Q B^T with B of Eq. 36); measurement noise ``r`` (c,).
    """

    def __init__(self, p, q, r):
        self.p = p
        self.q = float(q)
        self.r = [float(v) for v in np.atleast_1d(r)]
        self.started = False
        self.reset([0.0] * len(self.r))
        self.started = False

    @property
    def x(self):
        return np.array(self._x)

    @property
    def P(self):
        return np.array(self._P)

    def first(self):
        """[z_k estimate] per component, as floats."""
        return [xc[0] for xc in self._x]

    def reset(self, z):
        p = self.p
        self._x = [[float(v)] * p for v in z]
        self._P = [[[r if i == j else 0.0 for j in range(p)] for i in range(p)] for r in self.r]
        self.started = True

    def shift(self, delta):
        """Add ``delta`` (c,) to the first state and q to its variance (the model-driven KF)."""
        for c, d in enumerate(delta):
            self._x[c][0] += float(d)
            self._P[c][0][0] += self.q

    def predict(self, phi):
        """X^- = F X, P^- = F P F^T + B Q B^T with F the companion matrix of ``phi`` (c, p)."""
        p = self.p
        if p == 2:                                # the default order, written out
            for c, (f0, f1) in enumerate(phi):
                (x0, x1), ((p00, p01), (p10, p11)) = self._x[c], self._P[c]
                self._x[c] = [f0 * x0 + f1 * x1, x0]
                a0, a1 = f0 * p00 + f1 * p10, f0 * p01 + f1 * p11     # first row of F P
                self._P[c] = [[f0 * a0 + f1 * a1 + self.q, a0], [f0 * p00 + f1 * p01, p00]]
            return
        for c, ph in enumerate(phi):
            ph = [float(v) for v in ph]
            x, P = self._x[c], self._P[c]
            self._x[c] = [sum(ph[i] * x[i] for i in range(p))] + x[:-1]        # Eq. 33, 35
            # F P: first row phi^T P, then rows 0..p-2 of P; then (F P) F^T the same on columns
            fp = [[sum(ph[k] * P[k][j] for k in range(p)) for j in range(p)]] + P[:-1]
            new = [[sum(ph[k] * row[k] for k in range(p))] + row[:-1] for row in fp]
            new[0][0] += self.q
            self._P[c] = new

    def update(self, z):
        """Correct with ``z`` (c,); returns the innovations (c,) (Eq. 37-39, 19-20)."""
        p = self.p
        out = []
        if p == 2:                                # the default order, written out
            for c, zc in enumerate(z):
                (x0, x1), ((p00, p01), (p10, p11)) = self._x[c], self._P[c]
                e = float(zc) - x0
                s = p00 + self.r[c]
                k0, k1 = p00 / s, p10 / s
                self._x[c] = [x0 + k0 * e, x1 + k1 * e]
                self._P[c] = [[p00 - k0 * k0 * s, p01 - k0 * k1 * s],
                              [p10 - k1 * k0 * s, p11 - k1 * k1 * s]]
                out.append(e)
            return out
        for c, zc in enumerate(z):
            x, P = self._x[c], self._P[c]
            e = float(zc) - x[0]                                               # Eq. 37
            s = P[0][0] + self.r[c]                                            # Eq. 38
            k = [P[i][0] / s for i in range(p)]                                # Eq. 39
            self._x[c] = [x[i] + k[i] * e for i in range(p)]
            self._P[c] = [[P[i][j] - k[i] * k[j] * s for j in range(p)] for i in range(p)]
            out.append(e)
        return out


_SQRT2PI = math.sqrt(2.0 * math.pi)
_add = np.add.reduce                  # sum along an axis, without ndarray.sum's wrapper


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


class AlbedoEstimatorCore(Stateful):
    """Albedo estimation for the three components of the CSS vector.

    ``AlbedoEstimatorCore(constellation, mode="ar", ar_order=2, rls_forgetting=1.0, q=1e-5, r=None,
    noise_std=0.02, attitude_lag=0.0, gamma0=0.1, rls_input="estimate", frame="inertial")``:
    ``q`` [A^2] process noise of each component per step,
    ``r`` [A^2] measurement noise (default: noise_std^2 sum_i n_i n_i^T, the photodiode noise in
    the vector); ``attitude_lag`` [s]: the attitude input is this old (a filter estimate fed back
    around the loop) and is carried forward with the ``omega_B`` input before use; ``gamma0``:
    the RLS starts from phi = [1, 0 ..] (a random walk) with covariance gamma0 I, a prior that
    keeps stage 1 from shrinking phi towards 0 on noisy data; ``rls_input``: stage 1 learns from
    stage 2's filtered values ("estimate") or from z ("measurement", Eq. 29 literally);
    ``frame``: the components are filtered in N ("inertial"), where the albedo changes at the
    orbital rate, or in B ("body", the paper's wording), where the tumbling turns it quickly.
    """

    STATE = ("rls", "kf", "history", "n_history", "previous_model", "skipped", "visible",
             "values")

    def __init__(self, constellation, mode="ar", ar_order=2, rls_forgetting=1.0, q=1e-5,
                 r=None, noise_std=0.02, attitude_lag=0.0, gamma0=0.1, rls_input="estimate",
                 frame="inertial"):
        if mode not in MODES:
            raise ConfigError(f"mode={mode!r}: choose one of {', '.join(MODES)}")
        if rls_input not in ("measurement", "estimate"):
            raise ConfigError(f"rls_input={rls_input!r}: choose 'measurement' or 'estimate'")
        self.rls_input = rls_input
        if frame not in ("body", "inertial"):
            raise ConfigError(f"ar_frame={frame!r}: choose 'body' (the paper) or 'inertial'")
        self.frame = frame
        if isinstance(ar_order, bool) or int(ar_order) != ar_order or not 1 <= ar_order <= 20:
            raise ConfigError(f"ar_order={ar_order!r} must be an integer from 1 to 20")
        if not (q > 0.0 and math.isfinite(q)):
            raise ConfigError(f"process noise q={q} must be > 0")
        if not (attitude_lag >= 0.0):
            raise ConfigError(f"attitude_lag={attitude_lag} s must be >= 0")
        self.constellation = constellation
        self.mode = mode
        self.p = int(ar_order) if mode == "ar" else 1
        n = constellation.normals_B
        r_diag = noise_std ** 2 * np.einsum("ki,ki->i", n, n) if r is None else np.full(3, float(r))
        if not np.all(r_diag > 0):
            raise ConfigError("measurement noise r must be > 0 (set noise_std or r)")
        self.r = r_diag
        self.rls = RecursiveLeastSquares(self.p, rls_forgetting, gamma0)
        self.kf = CompanionKalman(self.p, q, r_diag)
        self.history = [[0.0] * self.p for _ in range(3)]   # [z_{k-1} .. z_{k-p}] per component
        self.n_history = 0
        self.attitude_lag = float(attitude_lag)
        self.previous_model = None
        self.skipped = 0
        self.visible = False
        self.values = {"albedo_meas_B": [0.0] * 3, "albedo_est_B": [0.0] * 3,
                       "y_corr_B": [0.0] * 3, "ar_phi_sum": [0.0] * 3, "skipped": [0.0],
                       "albedo_visible": [0.0]}

    def _attitude(self, sigma_BN, omega_B):
        if self.attitude_lag <= 0.0:
            return sigma_BN
        # the attitude is attitude_lag old: carry it forward with the body rate
        return mrp_advance(sigma_BN, omega_B, self.attitude_lag)

    def step(self, y_css_B, sigma_BN, sHat_N, shadow, sun_distance, r_BN_N,
             omega_B=(0.0, 0.0, 0.0), albedo_model_B=None):
        """One sample; returns ``self.values`` (albedo_meas_B, albedo_est_B, y_corr_B, ...)."""
        out = self.values
        # plain floats from here on: numpy scalars make every operation below several times slower
        y = list(map(float, y_css_B))
        sigma = tuple(map(float, sigma_BN))
        s_N = tuple(map(float, sHat_N))
        r_N = tuple(map(float, r_BN_N))
        omega = tuple(map(float, omega_B))
        shadow, sun_distance = float(shadow), float(sun_distance)
        total = (sum(y) + sum(sigma) + sum(s_N) + shadow + sun_distance + sum(r_N) + sum(omega)
                 + (sum(albedo_model_B) if albedo_model_B is not None else 0.0))
        if not math.isfinite(total):
            self.skipped += 1
            out["skipped"] = [float(self.skipped)]
            out["y_corr_B"] = y
            return out
        sigma = self._attitude(sigma, omega)
        h = predicted_vector(self.constellation, mrp_rotate(sigma, s_N),
                             flux_factor(shadow, sun_distance))
        z = [y[0] - h[0], y[1] - h[1], y[2] - h[2]]
        out["albedo_meas_B"] = z
        self.visible = sees_sunlit_ground(r_N, s_N)
        out["albedo_visible"] = [1.0 if self.visible else 0.0]
        if not self.visible:
            # nothing to estimate: the albedo is zero; the filters wait for the next pass
            self.kf.started = False
            self.n_history = 0
            self.previous_model = None
            out["albedo_est_B"] = [0.0, 0.0, 0.0]
            out["y_corr_B"] = y
            out["skipped"] = [float(self.skipped)]
            return out
        kf = self.kf
        inertial = self.frame == "inertial"
        if inertial:
            # the albedo reaches the spacecraft from below: in N it varies at the orbital rate,
            # in B at the tumbling rate; filter it in N ([NB] = [BN(-sigma)]), return it in B
            back = (-sigma[0], -sigma[1], -sigma[2])
            z = list(mrp_rotate(back, z))
        if self.mode == "ar":
            self._ar_stages(z)
        else:
            m = [float(v) for v in albedo_model_B]
            self._model_driven(z, list(mrp_rotate(back, m)) if inertial else m)
        estimate = kf.first()
        if inertial:
            estimate = mrp_rotate(sigma, estimate)
        out["albedo_est_B"] = list(estimate)
        out["y_corr_B"] = [y[0] - estimate[0], y[1] - estimate[1], y[2] - estimate[2]]
        out["skipped"] = [float(self.skipped)]
        return out


    def _ar_stages(self, z):
        """Stage 2 (Kalman filter on the companion form) with ``z``, then stage 1 (RLS)."""
        kf = self.kf
        if not kf.started:
            kf.reset(z)
        else:
            kf.predict(self.rls._phi)
            kf.update(z)
        # stage 1 learns from the measurements (Eq. 29) or from stage 2's filtered values
        sample = z if self.rls_input == "measurement" else kf.first()
        if self.n_history >= self.p:
            self.rls.update(self.history, sample)
        self.history = [[v] + h[:-1] for v, h in zip(sample, self.history)]
        self.n_history += 1
        self.values["ar_phi_sum"] = [float(sum(ph)) for ph in self.rls._phi]

    def _model_driven(self, z, m):
        """The KF driven by the model's albedo ``m`` (in the filter's frame), corrected by z."""
        kf = self.kf
        if not kf.started or self.previous_model is None:
            kf.reset(z)
        else:
            kf.shift([m[i] - self.previous_model[i] for i in range(3)])
            kf.update(z)
        self.previous_model = m


class PhotodiodeAlbedoCore(Stateful):
    """The two-stage AR albedo estimator run on each photodiode's current (beside the paper's
    three components of the summed vector, :class:`AlbedoEstimatorCore`).

    The albedo measurement of photodiode i is z_i = I_i - bias_i - k g_i (n_i . s_B), its current
    less the direct sun predicted at the attitude input. Each z_i is an AR(p) series (Eq. 28):
    stage 1 (RLS) learns its parameters from stage 2's estimates, stage 2 (Kalman filter on the
    companion form, Eq. 33-39) estimates it.

    The attitude input may be uncertain (an attitude filter's estimate fed back): with its
    covariance ``P_sigma`` (the filter's diagonal of the MRP covariance, 1-sigma angle
    theta = 4 sqrt(max P) / (1 + |sigma|^2)), a lit photodiode's z_i also carries the attitude
    error times the cosine law's slope k g_i sin(angle to the sun), and its variance is added to
    that photodiode's R; the sun direction within max(3 theta, ``edge_margin_deg``) of a
    photodiode's field-of-view edge leaves it uncorrected for the step (the current jumps from
    k g_i cos(fov) to 0 at the edge, so which side the sun is on is not known). With an exact
    attitude (a star tracker; P_sigma 0) every photodiode is corrected. An uncorrected filter
    carries its estimate forward by the AR prediction.

    A real photodiode's current cannot be negative (``clipped``): a dark photodiode reads
    max(0, a + e), e ~ N(0, noise_std^2), whose mean is not a (:func:`clipped_gaussian`); the
    update uses that mean, its slope and its variance (an extended Kalman update).

    The albedo current on a tumbling photodiode is smooth: it rises and falls as the photodiode
    turns towards the Earth and away. Its prior model (AR(2), stage 1's starting point) is a
    damped trend, z_k - z_{k-1} = trend (z_{k-1} - z_{k-2}) + e_k, phi = [1 + trend, -trend], with
    process noise ``q`` = var(e) [A^2] per step; a random walk (phi = [1, 0]) lags a change that
    lasts tens of steps. The defaults, trend 0.94 and q = (0.0004 A)^2 = 1.6e-7, were identified
    once from the reference albedo currents of the paper trajectory (seed 1, CERES 2018 clear sky,
    the 24 photodiodes while they see the albedo): lag-1 correlation of the step changes 0.943,
    what remains 0.0004 A RMS. Stage 1 then adapts phi per photodiode.
    Outputs: ``I_albedo_est`` (k,) [A], each clamped at 0; ``albedo_est_B`` = sum_i n_i
    I_albedo_est_i, ``albedo_meas_B`` = sum_i n_i z_i, ``y_corr_B`` = y_css - albedo_est_B with
    y_css = sum_i I_i n_i [A], in B; ``ar_phi_sum``: the sum of each photodiode's AR parameters,
    as (mean, min, max) over the photodiodes; ``updated``: photodiodes corrected in this step.

    Arrays hold the photodiodes along their last axis, so that every element of the small
    per-photodiode matrices is one contiguous row of k values: ``x`` (p, k) stage 2's states,
    ``P`` (p, p, k) their covariances, ``phi`` (p, k) and ``gamma`` (p, p, k) stage 1's
    parameters and covariances, ``history`` (p, k). A step is then a few dozen numpy operations
    on rows of 24, whatever p.
    """

    STATE = ("phi", "gamma", "x", "P", "history", "n_history", "started", "skipped", "visible",
             "neg_log_likelihood", "values")

    def __init__(self, constellation, ar_order=2, rls_forgetting=1.0, q=1.6e-7, noise_std=0.02,
                 attitude_lag=0.0, gamma0=0.1, edge_margin_deg=0.0, clipped=True, trend=0.94,
                 likelihood=False):
        if isinstance(ar_order, bool) or int(ar_order) != ar_order or not 1 <= ar_order <= 20:
            raise ConfigError(f"ar_order={ar_order!r} must be an integer from 1 to 20")
        for name, value in (("q_photodiode", q), ("noise_std", noise_std)):
            if not (value > 0.0 and math.isfinite(value)):
                raise ConfigError(f"{name}={value} must be > 0")
        if not (0.0 < rls_forgetting <= 1.0):
            raise ConfigError(f"rls_forgetting={rls_forgetting} must be in (0, 1]")
        if not (attitude_lag >= 0.0):
            raise ConfigError(f"attitude_lag={attitude_lag} s must be >= 0")
        if not (0.0 <= edge_margin_deg < 90.0):
            raise ConfigError(f"edge_margin_deg={edge_margin_deg} must be in [0, 90)")
        if not (0.0 <= trend < 1.0):
            raise ConfigError(f"trend={trend} must be in [0, 1)")
        self.constellation = constellation
        k = self.k = len(constellation)
        p = self.p = int(ar_order)
        self.noise_std = float(noise_std)
        self.q = float(q)
        self.lam = float(rls_forgetting)
        self.clipped = bool(clipped)
        self.attitude_lag = float(attitude_lag)
        self.edge_margin = math.radians(edge_margin_deg)
        self.normals = constellation.normals_B
        self.cos_fov, self.fov = constellation.cos_fov, constellation.fov
        self.gain = constellation.i_max * constellation.scale        # g [A]
        self.gain2 = self.gain * self.gain
        self.bias = constellation.bias
        phi0 = [1.0 + trend, -trend] if p == 2 else [1.0] + [0.0] * (p - 1)
        self.phi = np.repeat(np.array(phi0)[:, None], k, axis=1)     # (p, k) stage 1
        self.gamma = np.repeat((np.eye(p) * float(gamma0))[:, :, None], k, axis=2)
        # stage 2's start: every past value the first reading, differing from it by the damped
        # trend's step change, whose variance is q / (1 - trend^2)
        lags = np.arange(p)
        P0 = self.noise_std ** 2 + q / (1.0 - (trend if p == 2 else 0.0) ** 2) \
            * np.minimum.outer(lags, lags)
        self._P0 = np.repeat(P0[:, :, None], k, axis=2)              # (p, p, k)
        self.x = np.zeros((p, k))                                    # (p, k) stage 2
        self.P = self._P0.copy()
        self.history = np.zeros((p, k))          # [z_{k-1} .. z_{k-p}] of each photodiode
        self.n_history = 0
        self.started = False
        self.skipped = 0
        self.visible = False
        # with ``likelihood``, the sum over the corrections of e^2 / S + ln S (innovation e, its
        # variance S): twice the negative log-likelihood of the readings under the model, up to
        # a constant (for identifying the prior: examples/identify_ar_prior.py)
        self.likelihood = bool(likelihood)
        self.neg_log_likelihood = 0.0
        self._rows = np.zeros((3, k))            # z, estimate and I, projected together
        self.values = {"I_albedo_est": [0.0] * k, "albedo_meas_B": [0.0] * 3,
                       "albedo_est_B": [0.0] * 3, "y_corr_B": [0.0] * 3, "ar_phi_sum": [0.0] * 3,
                       "skipped": [0.0], "albedo_visible": [0.0], "updated": [0.0]}

    def _measurements(self, I, finite, sigma, s_N, factor, P_sigma):
        """(z, direct, use, extra) for the currents ``I`` at the attitude ``sigma`` whose MRP
        covariance diagonal is ``P_sigma``: the albedo measurements z = I - bias - direct, the
        direct-sun currents, the photodiodes to correct (``finite`` and away from their
        field-of-view edge; a bool array) and the variance the attitude error adds to each [A^2]
        (None with an exact attitude)."""
        ss = sigma[0] * sigma[0] + sigma[1] * sigma[1] + sigma[2] * sigma[2]
        p_max = max(map(float, P_sigma))
        theta = 4.0 * math.sqrt(p_max) / (1.0 + ss) if p_max > 0.0 else 0.0
        c = self.normals @ np.array(mrp_rotate(sigma, s_N))
        lit = in_field_of_view(c, self.cos_fov)
        lit_c = c * lit
        direct = self.gain * (factor * lit_c)
        margin = max(3.0 * theta, self.edge_margin)
        use = finite
        if margin > 0.0:
            away = np.abs(np.arccos(np.minimum(c, 1.0)) - self.fov) >= margin
            use = away if finite is None else finite & away
        elif use is None:
            use = np.ones(self.k, dtype=bool)
        # (k g sin(angle) theta)^2 on the lit photodiodes
        extra = self.gain2 * (factor * factor * theta * theta) * (lit - lit_c * c) if theta \
            else None
        return I - self.bias - direct, direct, use, extra

    def _predict(self):
        """X^- = F X, P^- = F P F^T + B Q B^T for every photodiode (Eq. 33-36), F the companion
        matrix of phi: its first row phi, then the shift."""
        phi, x, P = self.phi, self.x, self.P
        first = _add(phi * x, 0)
        x[1:] = x[:-1]                                     # in place: x is this core's own
        x[0] = first
        FP = np.empty_like(P)                              # F P: rows phi^T P, P[0], .. P[p-2]
        FP[0] = _add(phi[:, None, :] * P, 0)
        FP[1:] = P[:-1]
        P = np.empty_like(FP)                              # (F P) F^T: the same on columns
        P[:, 0] = _add(FP * phi[None, :, :], 1)
        P[:, 1:] = FP[:, :-1]
        P[0, 0] += self.q
        self.P = P

    def _correct(self, I, z, direct, use, extra):
        """Stage 2's correction where ``use``: the reading I (clipped model) or z, with the
        attitude's ``extra`` variance [A^2]; returns how many photodiodes were corrected."""
        std = self.noise_std
        x0 = self.x[0]
        if self.clipped:
            mean, var, H = clipped_gaussian(x0 + self.bias + direct, std)
            e = I - mean
            PH = self.P[:, 0] * H                          # P H^T (p, k), H on the first state
            S = H * PH[0] + var
        else:
            e = z - x0
            PH = self.P[:, 0]
            S = PH[0] + std * std
        if extra is not None:
            S = S + extra
        K = PH * (use / S)                                 # no gain where not corrected
        self.x = self.x + K * e
        self.P = self.P - K[:, None, :] * PH[None, :, :]
        count = int(np.count_nonzero(use))
        if count and self.likelihood:
            self.neg_log_likelihood += float(np.dot(use, e * e / S + np.log(S)))
        return count

    def _learn(self, use):
        """Stage 1 (RLS, Eq. 30-32) where ``use``, from stage 2's estimate as the sample."""
        if self.n_history < self.p:
            return
        h, G = self.history, self.gamma
        gx = _add(G * h[None, :, :], 1)              # Gamma x (p, k)
        K = gx * (use / (self.lam + _add(h * gx, 0)))
        err = self.x[0] - _add(h * self.phi, 0)
        self.phi = self.phi + K * err
        G = G - K[:, None, :] * gx[None, :, :]
        if self.lam != 1.0:                                # forget only where corrected
            G = G * np.where(use, 1.0 / self.lam, 1.0)
        self.gamma = G

    def step(self, currents, sigma_BN, sHat_N, shadow, sun_distance, r_BN_N,
             omega_B=(0.0, 0.0, 0.0), P_sigma=(0.0, 0.0, 0.0)):
        """One sample of the ``currents`` [A] (k,) at the attitude ``sigma_BN`` whose MRP
        covariance diagonal is ``P_sigma``; returns ``self.values``."""
        out = self.values
        sigma = tuple(map(float, sigma_BN))
        s_N = tuple(map(float, sHat_N))
        r_N = tuple(map(float, r_BN_N))
        omega = tuple(map(float, omega_B))
        shadow, sun_distance = float(shadow), float(sun_distance)
        if not (math.isfinite(sum(sigma) + sum(s_N) + shadow + sun_distance + sum(r_N)
                              + sum(omega)) and sun_distance > 0.0):
            self.skipped += 1               # no attitude or geometry: hold everything
            out["skipped"] = [float(self.skipped)]
            return out
        I = np.array(currents, dtype=float)
        any_nan = not math.isfinite(float(_add(I)))
        if any_nan:
            nan = ~np.isfinite(I)
            self.skipped += int(nan.sum())  # a NaN current skips that photodiode alone
            I[nan] = 0.0                    # (its reading is not used; 0 keeps the rows finite)
        if self.attitude_lag > 0.0:
            sigma = mrp_advance(sigma, omega, self.attitude_lag)
        z, direct, use, extra = self._measurements(I, ~nan if any_nan else None, sigma, s_N,
                                                   flux_factor(shadow, sun_distance), P_sigma)
        self.visible = sees_sunlit_ground(r_N, s_N)
        count = 0
        if not self.visible:
            # nothing to estimate: the albedo is zero; the filters wait for the next pass
            self.started = False
            self.n_history = 0
            estimate = np.zeros(self.k)
        else:
            if not self.started:
                self.x = np.repeat((z * use)[None, :], self.p, axis=0)
                self.P = self._P0.copy()
                self.started = True
            else:
                self._predict()
            count = self._correct(I, z, direct, use, extra)
            np.maximum(self.x, 0.0, out=self.x)       # an albedo current cannot be negative
            self._learn(use)
            self.history[1:] = self.history[:-1]
            self.history[0] = self.x[0]
            self.n_history += 1
            estimate = self.x[0]
        if any_nan:
            z = np.where(nan, 0.0, z)
        self._publish(z, estimate, I, count)
        return out

    def _publish(self, z, estimate, I, count):
        out = self.values
        rows = self._rows
        rows[0], rows[1], rows[2] = z, estimate, I
        (m1, m2, m3), (e1, e2, e3), (y1, y2, y3) = (rows @ self.normals).tolist()
        out["I_albedo_est"] = estimate.tolist()
        out["albedo_meas_B"] = [m1, m2, m3]
        out["albedo_est_B"] = [e1, e2, e3]
        out["y_corr_B"] = [y1 - e1, y2 - e2, y3 - e3]
        sums = _add(self.phi, 0).tolist()
        out["ar_phi_sum"] = [sum(sums) / len(sums), min(sums), max(sums)]
        out["skipped"] = [float(self.skipped)]
        out["albedo_visible"] = [1.0 if self.visible else 0.0]
        out["updated"] = [float(count)]
