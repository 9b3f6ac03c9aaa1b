"""AttitudeFilter FMU: EKF with MRPs, SVD, or SVD-aided EKF on TAM + CSS or CSS alone.

The constellation is fixed when the FMU is built (the same file as CssAlbedo's). The slave only
maps variables; the filters are in :mod:`fmus.estimators.attitude_filter`.
"""

from fmus.common.constants import AU
from fmus.common.errors import ConfigError
from fmus.css_albedo.fmu_css_albedo import bundled_constellation
from fmus.estimators.attitude_filter import AttitudeFilterCore
from fmus.estimators.onboard_albedo import OnboardAlbedo, onboard_map
from fmus.slavekit import CoreSlave

OUTPUTS = {
    "sigma_BN_est": (3, "1", "estimated attitude, MRP of B relative to N"),
    "omega_est_B": (3, "rad/s", "estimated body rate (gyro less the estimated bias), in B"),
    "gyro_bias_est_B": (3, "rad/s", "estimated gyro bias, in B"),
    "P_sigma_diag": (3, "1", "covariance diagonal of the MRP"),
    "P_bias_diag": (3, "rad2/s2", "covariance diagonal of the gyro bias"),
    "P_sigma_offdiag": (3, "1", "covariance of the MRP off the diagonal: (1,2), (1,3), (2,3)"),
    "innov_css_B": (3, "A", "CSS innovation: the vector's, or on the photodiode path "
                    "sum_i e_i n_i over the photodiodes used (EKF)"),
    "innov_sigma": (3, "1", "MRP innovation of the SVD-aided EKF (the SVD's attitude less the "
                    "prediction)"),
    "innov_tam_B": (3, "T", "magnetometer innovation"),
    "skipped": (1, "1", "updates skipped for NaN or missing measurements"),
    "rejected": (1, "1", "updates refused by the innovation gate"),
    "repairs": (1, "1", "times the covariance was repaired to stay positive definite"),
    "css_used": (1, "1", "photodiodes used in this step's update (photodiode path)"),
    "css_skipped": (1, "1", "photodiode samples skipped for a NaN current or albedo"),
    "css_rejected": (1, "1", "photodiode samples refused by the innovation gate"),
    "css_scale_est": (-1, "1", "estimated scale factor of each photodiode (calibrate; the "
                      "constellation file's otherwise)"),
    "css_bias_est": (-1, "A", "estimated bias of each photodiode (calibrate)"),
    "css_scale_std": (-1, "1", "1 sigma of css_scale_est (0: not estimated)"),
    "css_bias_std": (-1, "A", "1 sigma of css_bias_est (0: not estimated)"),
    "css_normal_std": (-1, "rad", "1 sigma of the direction of each photodiode's estimated normal "
                       "(calibrate = full; 0: not estimated)"),
    "albedo_scale_est": (1, "1", "estimated scale of the onboard albedo model (albedo_in_model; "
                         "1 otherwise)"),
    "P_albedo_scale": (1, "1", "variance of albedo_scale_est (albedo_in_model; 0 otherwise)"),
}

_PARAMS = {
    "method": ("auto", "", "auto (mekf with albedo_in_model, else ekf), ekf (EKF on MRPs), mekf (multiplicative EKF: the covariance of the "
               "body-frame rotation error), svd or svd_ekf (SVD-aided EKF)"),
    "sensors": ("tam_css", "", "tam_css (magnetometer and CSS), css (CSS only, ekf or mekf) or tam "
                "(gyro and magnetometer only, the baseline)"),
    "css_measurement": ("photodiodes", "", "photodiodes (each current I less I_albedo) or "
                        "vector (the paper's Eq. 25: y_corr_B less albedo_B)"),
    "gyro_noise_std": (1e-4, "rad/s", "gyro white noise, 1 sigma per sample"),
    "bias_rw_std": (1e-7, "rad/s/s0.5", "gyro bias random walk density"),
    "tam_noise_std": (300e-9, "T", "magnetometer noise, 1 sigma per axis"),
    "css_noise_std": (0.02, "A", "photodiode noise, 1 sigma"),
    "css_model_std": (0.256, "A", "what the albedo correction leaves in the CSS vector, 1 sigma "
                      "per component (vector path; default: Model 4's, identified)"),
    "css_model_tau": (22.4, "s", "correlation time of what the albedo correction leaves in the "
                      "CSS vector (vector path)"),
    "albedo_rel_std": (0.61, "1", "uncertainty of the albedo current removed from a photodiode, "
                       "relative to it, 1 sigma (photodiode path, when I_albedo_var is not "
                       "given)"),
    "albedo_error_tau": (67.0, "s", "correlation time of the removed albedo's error (photodiode "
                         "path, without I_albedo_var): its variance weighs (1 + rho) / (1 - rho) "
                         "times, rho = exp(-step / tau)"),
    "albedo_var_tau": (239.0, "s", "correlation time of the removed albedo's error when "
                       "I_albedo_var comes with it (an estimator's)"),
    "albedo_var_scale": (0.535, "1", "the removed albedo's error variance over I_albedo_var (the "
                         "estimator's calibration; negative: I_albedo_var not used)"),
    "rate_accel_std": (6e-4, "rad/s2", "how fast the body rate may change per axis while a "
                       "missing gyro sample is replaced by the last one (process noise)"),
    "gate": (25.0, "1", "innovation gate, squared Mahalanobis distance (0: off)"),
    "init_error_deg": (5.0, "deg", "initial attitude error about a seeded random axis"),
    "bias_std0": (1e-3, "rad/s", "initial gyro bias uncertainty, 1 sigma"),
    "shadow_min": (0.05, "1", "no sun update below this visible fraction of the sun"),
    "seed": (0, "", "seed of the initial error axis"),
    "albedo_in_model": (False, "", "the albedo in the measurement model (ekf or mekf, photodiode "
                        "path; method auto picks mekf): "
                        "each photodiode's current predicted with the onboard albedo model at the "
                        "estimated attitude, its scale a state; I_albedo is then not used"),
    "albedo_scale_std0": (0.28, "1", "initial uncertainty of the onboard albedo's scale, 1 sigma"),
    "albedo_scale_rw_std": (0.012, "1/s0.5", "random walk density of the onboard albedo's scale"),
    "albedo_iterations": (1, "", "albedo_in_model: the update is iterated up to this many times "
                          "(Gauss-Newton: the rows taken again at the updated estimate); 1: an EKF"),
    "albedo_model_rel_std": (0.126, "1", "error of the onboard albedo current, relative to it, "
                             "1 sigma (see docs/albedo-signal.md)"),
    "albedo_model_tau": (22.9, "s", "correlation time of the onboard albedo current's error"),
    "calibrate": ("none", "", "none, bias, bias_scale or full: each photodiode's bias (and scale "
                  "factor, and normal) as filter states (photodiode path, ekf or mekf)"),
    "css_bias_std0": (0.005, "A", "calibrate: initial 1 sigma of each photodiode's bias"),
    "css_scale_std0": (0.03, "1", "calibrate: initial 1 sigma of each photodiode's scale factor "
                       "error"),
    "css_misalignment_std0_deg": (1.0, "deg", "calibrate = full: initial RMS of each "
                                  "photodiode's normal direction error"),
    "albedo_dark_rel_std": (0.61, "1", "calibrate: uncertainty of the albedo removed from a "
                            "photodiode the sun does not light, relative to it, 1 sigma"),
    "albedo_dark_tau": (384.0, "s", "calibrate: correlation time of that error"),
}

#: the onboard albedo model's parameters (albedo_in_model): name -> (default, unit, description)
_ONBOARD = {
    "onboard_albedo": ("lookup", "", "onboard albedo model: lookup (the paper's Table 1, Model 3), "
                       "constant (onboard_albedo_constant, Model 4) or map (onboard_map_file)"),
    "onboard_grid_deg": (3.0, "deg", "cell size of the onboard albedo grid"),
    "onboard_edge_deg": (12.0, "deg", "width of the smooth field-of-view edge of the onboard "
                         "model"),
    "onboard_albedo_constant": (0.29, "1", "albedo of onboard_albedo = constant"),
    "onboard_season": (3, "", "season 1..4 (DJF, MAM, JJA, SON) of the lookup"),
    "onboard_sky": ("clear", "", "lookup table: clear (Table 1) or all (Table 2)"),
    "onboard_map_file": ("", "", "albedo map file or catalogue name of onboard_albedo = map (not "
                         "the map the CSS are simulated with)"),
}


class AttitudeFilter(CoreSlave):
    """Attitude estimation from gyro, magnetometer and corrected CSS (paper Sec. III, Fig. 19)."""

    description = ("Attitude filters on MRPs: EKF, SVD (Wahba) and SVD-aided EKF, with TAM + CSS "
                   "or CSS alone (Cilden-Guler et al. Sec. III)")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.constellation = bundled_constellation(self.resources)
        for name, (default, unit, text) in {**_PARAMS, **_ONBOARD}.items():
            self.add_param(name, default, unit, text)
        k = len(self.constellation)
        self.add_input("I", k, "A", "measured photodiode current (photodiode path)", axes=False)
        self.add_input("I_albedo", k, "A", "albedo current to remove from each photodiode (a "
                       "model's or an estimator's; photodiode path)", axes=False)
        self.add_input("I_albedo_var", k, "A2", "variance of I_albedo (an estimator's posterior; "
                       "negative, the start value: not given, albedo_rel_std applies)",
                       start=-1.0, axes=False)
        self.add_input("y_corr_B", 3, "A", "corrected CSS vector, in B (vector path)")
        self.add_input("albedo_B", 3, "A", "albedo vector to subtract from y_corr_B (a model's), in B")
        self.add_input("B_meas_B", 3, "T", "magnetometer measurement, in B", start=[2e-5, 0.0, 0.0])
        self.add_input("omega_meas_B", 3, "rad/s", "gyro measurement, in B")
        self.add_input("sHat_N", 3, "1", "unit sun vector in N", start=[1.0, 0.0, 0.0])
        self.add_input("B_N", 3, "T", "magnetic field model in N", start=[2e-5, 0.0, 0.0])
        self.add_input("shadow", 1, "1", "visible fraction of the solar disc", start=1.0)
        self.add_input("sun_distance", 1, "m", "distance to the sun", start=AU)
        self.add_input("r_BN_N", 3, "m", "spacecraft position in N (albedo_in_model)",
                       start=[7.1e6, 0.0, 0.0])
        self.add_input("gmst", 1, "rad", "Greenwich mean sidereal time (albedo_in_model)")
        self.add_input("sigma_BN_ref", 3, "1", "reference attitude for the start (the truth in "
                       "the paper's scenarios), read at initialisation only")
        for name, (size, unit, text) in OUTPUTS.items():
            self.add_output(name, k if size < 0 else size, unit, text, axes=size > 0)
        self.add_output("css_normals_est_B", 0, "1", "estimated unit normal of each photodiode, "
                        "in B (calibrate = full; the constellation file's otherwise)",
                        shape=(k, 3))

    def make_core(self):
        p = dict(self.params)
        onboard = {name: p.pop(name) for name in _ONBOARD}
        onboard_model = None
        if p.pop("albedo_in_model"):
            onboard_model = OnboardAlbedo(self.constellation, onboard_map(
                onboard["onboard_albedo"], onboard["onboard_grid_deg"],
                onboard["onboard_albedo_constant"], onboard["onboard_sky"],
                onboard["onboard_season"], onboard["onboard_map_file"]),
                edge_deg=onboard["onboard_edge_deg"])
        return AttitudeFilterCore(self.constellation, onboard=onboard_model, **p)

    def initial_outputs(self):
        p = self.params
        if p["css_measurement"] == "photodiodes" and p["sensors"] != "tam" \
                and not p["albedo_in_model"] and all(v != v for v in self.inputs["I_albedo"]):
            raise ConfigError("css_measurement='photodiodes' removes the I_albedo input from each "
                              "photodiode, but I_albedo is NaN (an ArAlbedoEstimator with "
                              "measurement='vector' does not estimate it): set that estimator's "
                              "measurement='photodiodes', or css_measurement='vector'")
        self.publish(self.core.start(self.inputs["sigma_BN_ref"], self.inputs["omega_meas_B"]))

    def step_outputs(self, t_end, step_size):
        i = self.inputs
        self.publish(self.core.step(step_size, i["omega_meas_B"], i["y_corr_B"], i["B_meas_B"],
                                    i["sHat_N"], i["B_N"], i["shadow"][0], i["sun_distance"][0],
                                    i["albedo_B"], i["I"], i["I_albedo"], i["r_BN_N"],
                                    i["gmst"][0], i["I_albedo_var"]))
