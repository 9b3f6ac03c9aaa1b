"""Attitude filters (paper Sec. III): the EKF on MRPs with gyro bias, the multiplicative EKF, the
single-frame SVD (Wahba) and the SVD-aided EKF, on TAM + CSS, CSS alone or TAM alone.

:class:`AttitudeFilterCore` is assembled once from its parameters
(:mod:`fmus.estimators.assembly`): a propagator (:mod:`fmus.estimators.propagation`: the
gyro-driven kinematics with their exact transition matrix), the parts of its state
(:mod:`fmus.estimators.parts`), its measurement models (:mod:`fmus.estimators.measurements`,
:mod:`fmus.estimators.albedo_measurement`) and an update policy
(:mod:`fmus.estimators.policies`). A step predicts, then corrects.

Missing data: a NaN gyro sample is replaced by the last one held, and the rate's possible change
meanwhile (``rate_accel_std``) inflates the process noise, so that the step's time is propagated
and not lost; a NaN or missing measurement skips that measurement (``skipped``; a photodiode's
alone: ``css_skipped``), an innovation beyond the gate is refused (``rejected``,
``css_rejected``), a covariance that loses positive definiteness is repaired (``repairs``).
"""

import math

import numpy as np

from ..common.attitude import mrp_compose_tuple, mrp_of_rotation_vector
from ..common.state import Stateful
from .blas import single_thread
from .assembly import CSS_MEASUREMENTS, METHODS, SENSORS, Assembly, check, resolve_method
from .css_model import flux_factor
from .kalman import LARGE, kalman_update, repair_covariance
from .measurements import Sample
from .parts import FilterState
from .propagation import hold_variance, propagate
from .rotation import attitude_error, rotation_gain as _rotation_gain, shadow_switch
from .single_frame import sun_information, wahba_svd

_ZERO3 = (0.0, 0.0, 0.0)
_sum = np.add.reduce
FULL_CHECK = 60           # steps between two factorisations of a covariance of more than LARGE states

DEFAULTS = dict(method="auto", sensors="tam_css", gyro_noise_std=1e-4, bias_rw_std=1e-7,
                tam_noise_std=300e-9, css_noise_std=0.02, css_model_std=0.256,
                css_model_tau=22.4, gate=25.0, init_error_deg=5.0, bias_std0=1e-3,
                shadow_min=0.05, seed=0, css_measurement="photodiodes", albedo_rel_std=0.61,
                albedo_error_tau=67.0, albedo_var_tau=239.0,
                albedo_scale_std0=0.28, albedo_scale_rw_std=0.012, albedo_model_rel_std=0.126,
                albedo_model_tau=22.9, albedo_iterations=1, rate_accel_std=6e-4,
                calibrate="none", css_bias_std0=0.005, css_scale_std0=0.03,
                css_misalignment_std0_deg=1.0, albedo_dark_rel_std=0.61, albedo_dark_tau=384.0,
                albedo_var_scale=0.535)


def check_parameters(parameters, albedo_in_model):
    """Refuse (ConfigError naming the parameters) a set of the core's parameters (a dict, the
    keys of DEFAULTS; the missing ones take their default) that cannot be built, with the albedo
    in the measurement model or not. The scenario's validation layer calls it before any FMU is
    instantiated; the core again when it is built."""
    p = {**DEFAULTS, **{k: v for k, v in parameters.items() if k in DEFAULTS}}
    numbers = {k: v for k, v in p.items() if k not in (
        "method", "sensors", "css_measurement", "seed", "albedo_iterations", "calibrate",
        "albedo_var_scale")}
    check(p["method"], p["sensors"], p["css_measurement"], bool(albedo_in_model), p["seed"],
          p["albedo_iterations"], p["calibrate"], **numbers)


class AttitudeFilterCore(Stateful):
    """One attitude estimator: ``AttitudeFilterCore(constellation, onboard=None, **parameters)``.

    Parameters (defaults in :data:`DEFAULTS`; units and derivations in docs/models.md and the FMU's
    descriptions): ``method`` auto | ekf | mekf | svd | svd_ekf (auto: :func:`resolve_method`),
    ``sensors`` tam_css | css | tam, ``css_measurement`` photodiodes | vector; the noise of the
    gyro [rad/s per sample], of its bias's random walk [rad/s/sqrt(s)], of the magnetometer [T]
    and of each photodiode [A]; ``css_model_std`` [A] what the albedo correction leaves per
    component of the vector and ``css_model_tau`` [s] its correlation time (vector path);
    ``albedo_rel_std`` the removed albedo's uncertainty relative to it and ``albedo_error_tau``
    [s] the correlation time of that error (photodiode path, when no variance comes with the
    removed albedo), ``albedo_var_tau`` [s] the correlation time of the error of a removed albedo
    that comes with its variance; ``gate`` the squared Mahalanobis
    distance beyond which a measurement is refused (0: off); ``init_error_deg`` and ``seed``: the
    start is the reference attitude turned by this angle about a seeded random axis;
    ``bias_std0`` [rad/s]; ``shadow_min``: no sun update below this visible fraction of the sun;
    ``rate_accel_std`` [rad/s^2]: how fast the rate may change while a gyro sample is held.

    The albedo in the measurement model (``onboard``: an
    :class:`~fmus.estimators.onboard_albedo.OnboardAlbedo`): the onboard model's scale is a state
    (``albedo_scale_std0``, random walk ``albedo_scale_rw_std`` [1/sqrt(s)]), its error
    ``albedo_model_rel_std`` of the scaled onboard current with the correlation time
    ``albedo_model_tau`` [s]; ``albedo_iterations`` > 1 iterates the update.

    Calibration in flight (``calibrate`` = bias | bias_scale | full,
    :mod:`fmus.estimators.calibration`): each photodiode's bias, scale factor and normal as
    states, starting from the constellation file with the 1-sigma ``css_bias_std0`` [A],
    ``css_scale_std0`` and ``css_misalignment_std0_deg`` [deg].
    """

    STATE = ("state", "omega_prev", "held_for", "steps", "skipped", "rejected", "repairs",
             "css_skipped", "css_rejected", "css_used", "rng", "values")

    def __init__(self, constellation, onboard=None, **parameters):
        unknown = set(parameters) - set(DEFAULTS)
        if unknown:
            raise TypeError(f"unknown parameter(s) {sorted(unknown)}")
        p = {**DEFAULTS, **parameters}
        check_parameters(p, onboard is not None)
        self.method = resolve_method(p["method"], onboard is not None)
        self.sensors, self.css_measurement = p["sensors"], p["css_measurement"]
        self.constellation, self.onboard = constellation, onboard
        self.parts = Assembly(constellation, self.method, self.sensors, self.css_measurement,
                              onboard, p)
        if self.parts.layout.size > LARGE:
            single_thread()                   # medium-sized matrices: fmus.estimators.blas
        self.propagator, self.policy = self.parts.propagator, self.parts.policy
        self.multiplicative = self.propagator.multiplicative
        self.use_css, self.use_tam = self.sensors != "tam", self.sensors != "css"
        self.gyro_noise_std, self.bias_rw_std = float(p["gyro_noise_std"]), float(p["bias_rw_std"])
        self.rate_accel_std = float(p["rate_accel_std"])
        self.shadow_min = float(p["shadow_min"])
        self.init_error = math.radians(p["init_error_deg"])
        self.bias_std0 = float(p["bias_std0"])
        self.rng = np.random.default_rng(int(p["seed"]))
        self.state = FilterState(self.parts.layout.size)
        rates = self.parts.layout.rates()
        self.q_rates = rates if rates is not None and rates.any() else None   # (none: constant)
        self.omega_prev, self.held_for, self.steps = None, 0.0, 0
        self._dt = None                        # the step the models' noise was set for
        self.skipped = self.rejected = self.repairs = 0
        self.css_skipped = self.css_rejected = self.css_used = 0
        self.values = {name: [0.0] * 3 for name in (
            "sigma_BN_est", "omega_est_B", "gyro_bias_est_B", "P_sigma_diag", "P_bias_diag",
            "P_sigma_offdiag", "innov_css_B", "innov_tam_B", "innov_sigma")}
        self.values.update({name: [0.0] for name in (
            "skipped", "rejected", "repairs", "css_used", "css_skipped", "css_rejected",
            "P_albedo_scale")})
        self.values["albedo_scale_est"] = [1.0]

    # the state, as the examples and the tests read and set it
    sigma = property(lambda self: self.state.sigma,
                     lambda self, v: setattr(self.state, "sigma", np.asarray(v, dtype=float)))
    bias = property(lambda self: self.state.bias,
                    lambda self, v: setattr(self.state, "bias", np.asarray(v, dtype=float)))
    P = property(lambda self: self.state.P, lambda self, v: setattr(self.state, "P", v))

    @property
    def scale(self):
        return self.parts.scale.value(self.state) if self.parts.scale else 1.0

    @scale.setter
    def scale(self, value):
        self.state.extra[self.parts.scale.offset - 6] = float(value)

    # --- start ----------------------------------------------------------------------------------
    def start(self, sigma_ref, omega_meas):
        """Initial estimate: ``sigma_ref`` turned by init_error about a random axis, bias 0."""
        axis = self.rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        turn = mrp_of_rotation_vector(*(self.init_error * axis))
        state = self.state
        state.sigma = np.array(mrp_compose_tuple(tuple(map(float, sigma_ref)), turn))
        state.bias = np.zeros(3)
        theta0 = max(self.init_error, math.radians(0.5))
        extra, extra_var = self.parts.layout.initial()
        state.extra = extra
        state.P = np.diag([self.propagator.initial_std(theta0) ** 2] * 3
                          + [self.bias_std0 ** 2] * 3 + extra_var.tolist())
        self.omega_prev = tuple(map(float, omega_meas))
        self.held_for = 0.0
        return self._publish(_ZERO3, _ZERO3)

    # --- one step -------------------------------------------------------------------------------
    def step(self, dt, omega_meas, y_corr_B, B_meas_B, sHat_N, B_N, shadow, sun_distance,
             albedo_B=(0.0, 0.0, 0.0), currents=None, albedo_currents=None, r_BN_N=None,
             gmst=0.0, albedo_variances=None):
        """Propagate over ``dt`` [s] to the new samples, then update. Returns ``self.values``.

        ``y_corr_B``, ``albedo_B`` [A]: the CSS vector and the albedo vector to subtract from it
        (vector path); ``currents``, ``albedo_currents`` [A] (k,): the photodiode currents and the
        albedo to remove from each (photodiode path; None: no CSS measurement), with
        ``albedo_variances`` [A^2] (k,) its variance when known (an estimator's; None or negative:
        the filter's own rule); with the albedo in the model the onboard model needs the position
        ``r_BN_N`` [m] in N and the sidereal angle ``gmst`` [rad]."""
        self._propagate(float(dt), tuple(map(float, omega_meas)))
        sample = self._sample(y_corr_B, albedo_B, currents, albedo_currents, albedo_variances,
                              B_meas_B, sHat_N, B_N, float(shadow), float(sun_distance), r_BN_N,
                              gmst)
        if dt != self._dt:
            self._dt = float(dt)
            self.parts.set_step(self._dt)
        innov_css, innov_tam, innov_sigma = self.policy.update(self, sample)
        # a large covariance (calibration) is factorised every FULL_CHECK steps, its diagonal
        # checked at the others
        self.steps += 1
        full = self.state.P.shape[0] <= LARGE or self.steps % FULL_CHECK == 0
        self.state.P, repaired = repair_covariance(self.state.P, full=full)
        self.repairs += int(repaired)
        return self._publish(innov_css, innov_tam, innov_sigma)

    def _propagate(self, dt, w):
        """The prediction over ``dt``; a NaN gyro sample is replaced by the last one, held."""
        hold_var = 0.0
        if not math.isfinite(w[0] + w[1] + w[2]):
            self.skipped += 1
            w = self.omega_prev
            hold_var = hold_variance(self.rate_accel_std, self.held_for, dt)
            self.held_for += dt
        else:
            self.held_for = 0.0
        s = self.state
        s.sigma, s.P = propagate(self.propagator, s.sigma, s.bias, s.P, self.omega_prev, w, dt,
                                 self.gyro_noise_std, self.bias_rw_std, self.q_rates, hold_var)
        self.omega_prev = w

    def _sample(self, y_corr_B, albedo_B, currents, albedo_currents, albedo_variances, B_meas_B,
                sHat_N, B_N, shadow, sun_distance, r_BN_N, gmst):
        """The step's measurements as a :class:`Sample` (None where not measured), and the count
        of skipped samples."""
        sample = Sample()
        s_N = tuple(map(float, sHat_N))
        sample.s_N = s_N
        css_ok = self._css(sample, y_corr_B, albedo_B, currents, albedo_currents,
                           albedo_variances, r_BN_N, gmst, sun_distance)
        sun_ok = self.use_css and css_ok and math.isfinite(sum(s_N) + shadow + sun_distance) \
            and sun_distance > 0
        B_meas, B_ref = tuple(map(float, B_meas_B)), tuple(map(float, B_N))
        tam_ok = self.use_tam and math.isfinite(sum(B_meas) + sum(B_ref))
        if (self.use_css and not sun_ok) or (self.use_tam and not tam_ok):
            self.skipped += 1
        sun_ok = sun_ok and shadow >= self.shadow_min
        sample.factor = flux_factor(shadow, sun_distance) if sun_ok else 0.0
        if not sun_ok:
            sample.vector = None
            if not (self.parts.photodiodes.has_bias and css_ok):
                sample.currents = None            # (dark readings calibrate the bias)
        if tam_ok:
            sample.B_meas, sample.B_ref = B_meas, B_ref
        return sample

    def _css(self, sample, y_corr_B, albedo_B, currents, albedo_currents, albedo_variances,
             r_BN_N, gmst, sun_distance):
        """Fill the sample's CSS fields; True if they are usable."""
        if self.css_measurement == "vector":
            yc, ya = tuple(map(float, y_corr_B)), tuple(map(float, albedo_B))
            css = (yc[0] - ya[0], yc[1] - ya[1], yc[2] - ya[2])
            sample.vector = css
            return math.isfinite(sum(css))
        if currents is None:
            return False
        I = np.array(currents, dtype=float)
        removed = np.zeros(I.size) if albedo_currents is None or self.onboard is not None \
            else np.array(albedo_currents, dtype=float)
        net = I - removed
        if not math.isfinite(float(_sum(net))):
            bad = ~(np.isfinite(I) & np.isfinite(removed))
            self.css_skipped += int(bad.sum())
            I = np.where(bad, np.nan, I)
            removed = np.where(bad, np.nan, removed)
            net = I - removed
        sample.currents, sample.removed, sample.net = I, removed, net
        if albedo_variances is not None:
            var = np.array(albedo_variances, dtype=float)
            if var.size == I.size and np.all(var >= 0.0):
                sample.removed_var = var
        if self.onboard is None:
            return True
        r = tuple(map(float, r_BN_N)) if r_BN_N is not None else (math.nan,) * 3
        gmst = float(gmst)
        if not (math.isfinite(sum(r) + gmst) and sum(v * v for v in r) > 0.0):
            return False
        d = sun_distance
        s_N = sample.s_N
        sample.geometry = (r, tuple(r[i] + d * s_N[i] for i in range(3)), gmst)
        return True

    def mrp_covariance(self):
        """(3, 3) covariance of the MRP (from the rotation error's in the multiplicative EKF)."""
        return self.propagator.mrp_covariance(self.state.sigma, self.state.P[:3, :3])

    def _publish(self, innov_css, innov_tam, innov_sigma=_ZERO3):
        out, s = self.values, self.state
        out["sigma_BN_est"] = s.sigma.tolist()
        w = self.omega_prev if self.omega_prev is not None else _ZERO3
        b = s.bias.tolist()
        out["omega_est_B"] = [float(w[0]) - b[0], float(w[1]) - b[1], float(w[2]) - b[2]]
        out["gyro_bias_est_B"] = b
        P6 = s.P[:6, :6].tolist()
        out["P_bias_diag"] = [P6[3][3], P6[4][4], P6[5][5]]
        P = P6 if not self.multiplicative else self.mrp_covariance().tolist()
        out["P_sigma_diag"] = [P[0][0], P[1][1], P[2][2]]
        out["P_sigma_offdiag"] = [P[0][1], P[0][2], P[1][2]]
        out["innov_css_B"] = list(map(float, innov_css))
        out["innov_tam_B"] = list(map(float, innov_tam))
        out["innov_sigma"] = list(map(float, innov_sigma))
        for name in ("skipped", "rejected", "repairs", "css_used", "css_skipped", "css_rejected"):
            out[name] = [float(getattr(self, name))]
        if self.parts.scale is not None:
            i = self.parts.scale.offset
            out["albedo_scale_est"] = [float(s.extra[i - 6])]
            out["P_albedo_scale"] = [float(s.P[i, i])]
        if self.parts.photodiodes.has_bias or "css_bias_est" not in out:
            out.update(self.parts.photodiodes.published(s, self.constellation))
        return out


__all__ = ["AttitudeFilterCore", "CSS_MEASUREMENTS", "DEFAULTS", "METHODS", "SENSORS",
           "attitude_error", "kalman_update", "repair_covariance", "resolve_method",
           "shadow_switch", "sun_information", "wahba_svd", "_rotation_gain"]
