"""ArAlbedoEstimator FMU: the two-stage AR albedo estimator, or the KF driven by an albedo model.

The constellation is fixed when the FMU is built (``resources/css_constellation.toml``, the same
file as CssAlbedo's). The slave only maps variables; the estimator is in
:mod:`fmus.estimators.ar`.
"""

import math

from fmus.common.constants import AU
from fmus.css_albedo.fmu_css_albedo import bundled_constellation
from fmus.common.errors import ConfigError
from fmus.estimators.ar import AlbedoEstimatorCore, PhotodiodeAlbedoCore
from fmus.slavekit import CoreSlave

OUTPUTS = {
    "albedo_meas_B": (3, "A", "albedo measurement z = y_css - predicted direct-sun vector, in B"),
    "albedo_est_B": (3, "A", "estimated albedo part of the CSS vector, in B"),
    "y_corr_B": (3, "A", "corrected CSS vector y_css - albedo_est, in B"),
    "ar_phi_sum": (3, "1", "sum of the AR parameters per filtered component (1: a random walk); on "
               "the photodiode path their mean, minimum and maximum over the photodiodes"),
    "skipped": (1, "1", "number of samples whose update was skipped (NaN or missing input)"),
    "albedo_visible": (1, "1", "1 when the spacecraft sees sunlit ground, else 0"),
    "updated": (1, "1", "photodiodes whose albedo filter was corrected in this step (photodiode "
                "path: those the sun cannot reach)"),
}


class ArAlbedoEstimator(CoreSlave):
    """Albedo estimation from the CSS vector (paper Sec. IV, Fig. 16)."""

    description = ("Two-stage AR albedo estimator (RLS + companion-form Kalman filter, "
                   "Cilden-Guler et al. Eq. 28-39), or a Kalman filter driven by an albedo model")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.constellation = bundled_constellation(self.resources)
        self._add_params()
        self._add_variables()

    def _add_params(self):
        self.add_param("measurement", "photodiodes", description="photodiodes (an AR filter on "
                       "each photodiode's current, input I) or vector (on the three components "
                       "of y_css_B, the paper's Eq. 25); mode model needs vector",
                       choices=("photodiodes", "vector"))
        self.add_param("mode", "ar", description="ar (the AR model, Fig. 16b) or model (a KF "
                       "driven by the albedo_model_B input, Fig. 16a)", choices=("ar", "model"))
        self.add_param("ar_order", 2, description="AR order p (see cosim.analysis.ar_order."
                       "aic_order)")
        self.add_param("rls_forgetting", 1.0, "1", "RLS forgetting factor per second in (0, 1] "
                       "(lam^step per step); 1 = Eq. 30-32")
        self.add_param("rls_input", "estimate", description="what stage 1 learns from: estimate "
                       "(stage 2's filtered values) or measurement (z itself)",
                       choices=("estimate", "measurement"))
        self.add_param("ar_frame", "inertial", description="frame the components are filtered "
                       "in: inertial (N) or body (B, as the paper writes it)",
                       choices=("inertial", "body"))
        self.add_param("rls_gamma0", 0.1, "1", "initial RLS covariance (prior on phi = [1, 0 ..])")
        self.add_param("q", 1e-5, "A2/s", "process noise of each component, variance per second "
                       "(vector path)")
        self.add_param("r", 0.0, "A2", "measurement noise variance per component; 0: "
                       "noise_std^2 sum_i n_i n_i^T")
        self.add_param("trend_tau", 17.5, "s", "prior of each photodiode's albedo current: the "
                       "time constant of its rate of change (photodiode path; 0: a random walk)")
        self.add_param("rate_std", 1.40e-3, "A/s", "prior of each photodiode's albedo current: "
                       "the 1-sigma of its rate of change (photodiode path)")
        self.add_param("edge_margin_deg", 0.0, "deg", "a photodiode whose field-of-view edge is "
                       "closer to the sun than this or than 3 sigma of the attitude input leaves "
                       "its albedo filter uncorrected (photodiode path)")
        self.add_param("clipped", True, description="the CSS currents are clipped at 0 (a "
                       "photodiode cannot deliver a negative current): dark readings are modelled "
                       "as such (photodiode path)")
        self.add_param("noise_std", 0.02, "A", "photodiode white noise, 1 sigma")
        self.add_param("use_calibration", False, description="use the css_scale, css_bias, "
                       "css_normals_B inputs (an attitude filter's calibration of the photodiodes) "
                       "and their 1-sigmas css_normal_std, css_scale_std, css_bias_std instead of "
                       "the constellation file's (photodiode path)")
        self.add_param("attitude_lag", 0.0, "s", "age of the attitude input (a filter estimate "
                       "fed back): it is carried forward this long with omega_B, plus "
                       "attitude_lag_steps communication steps")
        self.add_param("attitude_lag_steps", 0, description="age of the attitude input in "
                       "communication steps (1: a filter estimate fed back around the loop)")

    def _add_variables(self):
        k = len(self.constellation)
        self.add_input("I", k, "A", "measured photodiode current (photodiode path)", axes=False)
        self.add_input("y_css_B", 3, "A", "measured CSS vector (Eq. 25), in B (vector path)")
        self.add_input("sigma_BN", 3, "1", "attitude used for the sun model, MRP of B relative to N")
        self.add_input("omega_B", 3, "rad/s", "body rate used with attitude_lag")
        self.add_input("P_sigma_diag", 3, "1", "covariance diagonal of the attitude input's MRP "
                       "(an attitude filter's; 0: an exact attitude; photodiode path)")
        self.add_input("sHat_N", 3, "1", "unit sun vector in N", start=[1.0, 0.0, 0.0])
        self.add_input("shadow", 1, "1", "visible fraction of the solar disc", start=1.0)
        self.add_input("sun_distance", 1, "m", "distance to the sun", start=AU)
        self.add_input("r_BN_N", 3, "m", "spacecraft position in N", start=[7.1e6, 0.0, 0.0])
        self.add_input("albedo_model_B", 3, "A", "albedo vector of a model (mode model), in B")
        c = self.constellation
        self.add_input("css_scale", k, "1", "scale factor of each photodiode (use_calibration)",
                       start=c.scale.tolist(), axes=False)
        self.add_input("css_bias", k, "A", "bias of each photodiode (use_calibration)",
                       start=c.bias.tolist(), axes=False)
        self.add_input("css_normals_B", 0, "1", "unit normal of each photodiode, in B "
                       "(use_calibration)", start=c.normals_B.ravel().tolist(), shape=(k, 3))
        self.add_input("css_normal_std", k, "rad", "1 sigma of the direction of each photodiode's "
                       "normal in css_normals_B, which widens its field-of-view edge margin "
                       "(use_calibration; 0: exact normals)", start=[0.0] * k, axes=False)
        self.add_input("css_scale_std", k, "1", "1 sigma of css_scale (use_calibration; with "
                       "css_bias_std, the sun-lit photodiodes are corrected too, the "
                       "calibration's error in their R; 0: only the dark ones)", start=[0.0] * k,
                       axes=False)
        self.add_input("css_bias_std", k, "A", "1 sigma of css_bias (use_calibration; see "
                       "css_scale_std)", start=[0.0] * k, axes=False)
        self.add_output("I_albedo_est", k, "A", "estimated albedo current of each photodiode "
                        "(photodiode path; NaN on the vector path, which does not estimate it)",
                        axes=False)
        self.add_output("I_albedo_var", k, "A2", "posterior variance of I_albedo_est (photodiode "
                        "path; NaN on the vector path)", axes=False)
        self.add_output("I_albedo_pred", k, "A", "albedo current of each photodiode predicted "
                        "before this step's reading (independent of its noise; photodiode path, "
                        "NaN on the vector path)", axes=False)
        self.add_output("I_albedo_pred_var", k, "A2", "variance of I_albedo_pred (photodiode path; "
                        "NaN on the vector path)", axes=False)
        for name, (size, unit, text) in OUTPUTS.items():
            self.add_output(name, size, unit, text)

    def make_core(self):
        p = self.params
        if p["measurement"] not in ("photodiodes", "vector"):
            raise ConfigError(f"measurement={p['measurement']!r}: choose photodiodes or vector")
        if p["use_calibration"] and p["measurement"] != "photodiodes":
            raise ConfigError("use_calibration=true calibrates each photodiode: set "
                              "measurement='photodiodes' with it")
        if p["measurement"] == "photodiodes":
            if p["mode"] != "ar":
                raise ConfigError(f"mode={p['mode']!r} filters the summed vector: set "
                                  "measurement='vector' with it")
            return PhotodiodeAlbedoCore(
                self.constellation, ar_order=p["ar_order"], rls_forgetting=p["rls_forgetting"],
                trend_tau=p["trend_tau"], rate_std=p["rate_std"], noise_std=p["noise_std"],
                attitude_lag=p["attitude_lag"], attitude_lag_steps=p["attitude_lag_steps"],
                gamma0=p["rls_gamma0"], edge_margin_deg=p["edge_margin_deg"],
                clipped=p["clipped"])
        # the vector path estimates no photodiode's albedo: a reader of I_albedo_est gets NaN
        k = len(self.constellation)
        self.publish({name: [math.nan] * k for name in
                      ("I_albedo_est", "I_albedo_var", "I_albedo_pred", "I_albedo_pred_var")})
        return AlbedoEstimatorCore(
            self.constellation, mode=p["mode"], ar_order=p["ar_order"],
            rls_forgetting=p["rls_forgetting"], q=p["q"], r=(p["r"] or None),
            noise_std=p["noise_std"], attitude_lag=p["attitude_lag"], rls_input=p["rls_input"],
            frame=p["ar_frame"], gamma0=p["rls_gamma0"],
            attitude_lag_steps=p["attitude_lag_steps"])

    def _evaluate(self, dt):
        i = self.inputs
        if self.params["measurement"] == "photodiodes":
            if self.params["use_calibration"]:
                self.core.calibrate(i["css_scale"], i["css_bias"], i["css_normals_B"],
                                    i["css_normal_std"], i["css_scale_std"], i["css_bias_std"])
            self.publish(self.core.step(i["I"], i["sigma_BN"], i["sHat_N"], i["shadow"][0],
                                        i["sun_distance"][0], i["r_BN_N"], i["omega_B"],
                                        i["P_sigma_diag"], dt))
            return
        self.publish(self.core.step(
            i["y_css_B"], i["sigma_BN"], i["sHat_N"], i["shadow"][0], i["sun_distance"][0],
            i["r_BN_N"], i["omega_B"], i["albedo_model_B"] if self.params["mode"] == "model"
            else None, dt))

    def initial_outputs(self):
        if self.params["measurement"] == "photodiodes":
            # no estimate before the first step: an attitude fed back around a loop is not there
            # yet at initialisation (its start value, not an attitude, would seed the filters)
            return
        self._evaluate(0.0)

    def step_outputs(self, t_end, step_size):
        self._evaluate(step_size)
