"""An attitude filter assembled once from its parameters: a propagator, the parts of its state,
its measurement models and its update policy. A combination that cannot work is refused here,
at set-up, with a message that names the parameters and says what to change.

    method       auto | ekf | mekf | svd | svd_ekf
    sensors      tam_css | css | tam
    CSS path     photodiodes | vector          (css_measurement)
    albedo       removed (the I_albedo input) | in the model (an onboard albedo model, a state)

=> propagator: :class:`~fmus.estimators.propagation.AdditiveMrp` (ekf, svd, svd_ekf) or
   :class:`~fmus.estimators.propagation.Multiplicative` (mekf);
   models: the magnetometer (tam), one CSS model (the vector, the photodiodes, or the photodiodes
   with the albedo in the model), or the SVD's attitude (svd_ekf);
   policy: the EKF (ekf, mekf, svd_ekf) or the single-frame SVD (svd).
"""

import math

import numpy as np

from ..common.errors import ConfigError
from .albedo_measurement import PhotodiodesWithAlbedo
from .calibration import CALIBRATIONS, CalibratedPhotodiodes
from .measurements import CssVector, Magnetometer, Photodiodes
from .parts import AlbedoScale, Layout, NominalPhotodiodes
from .policies import EkfUpdate, SvdAttitude, SvdUpdate
from .propagation import AdditiveMrp, Multiplicative
from .single_frame import SingleFrame

METHODS = ("auto", "ekf", "mekf", "svd", "svd_ekf")
SENSORS = ("tam_css", "css", "tam")
CSS_MEASUREMENTS = ("photodiodes", "vector")


def resolve_method(method, albedo_in_model):
    """The filter ``method = "auto"`` stands for: the paper's EKF on MRPs. With the exact
    transition matrix the EKF on MRPs keeps the rotation about the sun line unobservable where
    nothing measures it, as the multiplicative EKF does (docs/albedo-signal.md); the CSS-only
    rows measured for both, with the albedo in the model and without, decide (see the docs).
    Any other method is returned as given."""
    if method != "auto":
        return method
    return "mekf" if albedo_in_model else "ekf"


def _choice(name, value, allowed):
    if value not in allowed:
        raise ConfigError(f"{name}={value!r}: choose one of {', '.join(allowed)}")


def check(method, sensors, css_measurement, albedo_in_model, seed, iterations, calibrate="none",
          **numbers):
    """Refuse what cannot be built (ConfigError naming the parameters)."""
    _choice("method", method, METHODS)
    _choice("sensors", sensors, SENSORS)
    _choice("css_measurement", css_measurement, CSS_MEASUREMENTS)
    _choice("calibrate", calibrate, CALIBRATIONS)
    if calibrate != "none" and (sensors == "tam" or css_measurement != "photodiodes"
                                or resolve_method(method, albedo_in_model) not in ("ekf", "mekf")
                                or albedo_in_model):
        raise ConfigError(f"calibrate={calibrate!r} calibrates each photodiode: it needs "
                          "sensors='tam_css' or 'css', css_measurement='photodiodes', method="
                          "'ekf' or 'mekf' and albedo_in_model=false (got sensors="
                          f"{sensors!r}, css_measurement={css_measurement!r}, method={method!r}, "
                          f"albedo_in_model={str(bool(albedo_in_model)).lower()})")
    for name, value in numbers.items():
        if not (value >= 0.0 and math.isfinite(value)):
            raise ConfigError(f"{name}={value} must be a finite number >= 0")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ConfigError(f"seed={seed!r} must be an integer >= 0")
    if isinstance(iterations, bool) or int(iterations) != iterations or not 1 <= iterations <= 20:
        raise ConfigError(f"albedo_iterations={iterations!r} must be an integer from 1 to 20")
    if method in ("svd", "svd_ekf") and sensors != "tam_css":
        raise ConfigError(f"method={method!r} needs two vector sensors: use sensors='tam_css' "
                          "(with one vector sensor only the ekf can estimate the attitude)")
    if sensors != "tam" and not numbers["css_noise_std"] > 0.0:
        raise ConfigError(f"css_noise_std=0 with sensors={sensors!r}: the filter weighs the CSS "
                          "by their inverse noise variance; give the photodiode noise (> 0 A)")
    if sensors != "css" and not numbers["tam_noise_std"] > 0.0:
        raise ConfigError(f"tam_noise_std=0 with sensors={sensors!r}: the filter weighs the "
                          "magnetometer by its inverse noise variance; give its noise (> 0 T)")
    if albedo_in_model:
        if sensors == "tam":
            raise ConfigError("albedo_in_model=true with sensors='tam': the albedo is measured "
                              "by the CSS, which sensors='tam' leaves out; use sensors='css' or "
                              "'tam_css', or albedo_in_model=false")
        if css_measurement != "photodiodes" or resolve_method(method, True) not in ("ekf", "mekf"):
            raise ConfigError("albedo_in_model needs method='ekf' or 'mekf' and css_measurement="
                              f"'photodiodes' (got method={method!r}, css_measurement="
                              f"{css_measurement!r})")


class Assembly:
    """The filter's parts (see the module docstring): ``propagator``, ``layout``, ``photodiodes``
    (the part with their gain, normals and bias), ``scale`` (the albedo scale part or None),
    ``models``, ``policy``."""

    def __init__(self, constellation, method, sensors, css_measurement, onboard, p):
        self.method = method
        self.propagator = Multiplicative if method == "mekf" else AdditiveMrp
        self.layout = Layout()
        calibrate = p.get("calibrate", "none")
        self.photodiodes = self.layout.add(
            NominalPhotodiodes(constellation) if calibrate == "none" else CalibratedPhotodiodes(
                constellation, calibrate, p["css_bias_std0"], p["css_scale_std0"],
                p["css_misalignment_std0_deg"]))
        self.scale = None
        if onboard is not None:
            self.scale = self.layout.add(AlbedoScale(p["albedo_scale_std0"],
                                                     p["albedo_scale_rw_std"]))
        n = self.layout.size
        normals = constellation.normals_B
        self.R_noise = p["css_noise_std"] ** 2 * (normals.T @ normals)
        # a single frame: what the correction leaves, at its size (no persistence to weigh)
        self.R_css = self.R_noise + np.eye(3) * p["css_model_std"] ** 2
        models = []
        if sensors != "tam" and method in ("ekf", "mekf"):
            models.append(self._css_model(constellation, css_measurement, onboard, n, p))
        if sensors != "css" and method != "svd":
            models.append(Magnetometer(n, p["tam_noise_std"]))
        self.solver = None
        if method in ("svd", "svd_ekf"):
            self.solver = SingleFrame(constellation, css_measurement, p["css_noise_std"] ** 2,
                                      p["albedo_rel_std"], self.R_css, p["tam_noise_std"] ** 2)
        if method == "svd":
            self.policy = SvdUpdate(self.solver, p["bias_std0"])
        else:
            if method == "svd_ekf":
                models.insert(0, SvdAttitude(n))
            self.policy = EkfUpdate(models, p["gate"], p["albedo_iterations"],
                                    solver=self.solver if method == "svd_ekf" else None)
        self.models = models

    def _css_model(self, constellation, css_measurement, onboard, n, p):
        if onboard is not None:
            return PhotodiodesWithAlbedo(n, constellation, self.photodiodes, self.scale, onboard,
                                         p["css_noise_std"], p["albedo_model_rel_std"],
                                         p["albedo_model_tau"])
        if css_measurement == "vector":
            return CssVector(n, constellation, self.R_noise, p["css_model_std"],
                             p["css_model_tau"])
        return Photodiodes(n, constellation, self.photodiodes, p["css_noise_std"],
                           p["albedo_rel_std"], p["albedo_error_tau"], p["albedo_var_tau"],
                           dark_rel_std=p["albedo_dark_rel_std"], dark_tau=p["albedo_dark_tau"],
                           var_scale=p["albedo_var_scale"])

    def set_step(self, dt):
        """The communication step [s], for the models whose noise depends on it."""
        for model in self.models:
            if hasattr(model, "set_step"):
                model.set_step(dt)
