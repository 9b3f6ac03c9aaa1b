"""The AttitudeTruth core: rigid-body truth attitude plus gyro, magnetometer and star tracker.

Samples are taken at every communication point (t = 0 and the end of each step) from one numpy
``Generator`` seeded with ``seed``: per sample 12 standard normals in the order gyro (3), gyro
random walk (3), magnetometer (3), star tracker (3); before the first sample, 4 for a random
initial attitude (if asked for) and 3 for the drawn part of the gyro bias.
"""

import math

import numpy as np

from ..common.attitude import mrp_switch, random_mrp
from ..common.errors import ConfigError, require_finite
from ..common.state import Stateful
from .rigid_body import RigidBody
from .sensors import gyro_sample, magnetometer_sample, star_tracker_sample

OUTPUTS = {
    "sigma_BN": (3, "1", "truth attitude MRP of B relative to N"),
    "omega_BN_B": (3, "rad/s", "truth body rate of B relative to N, in B"),
    "q_BN": (4, "1", "truth attitude quaternion (x, y, z, w), B relative to N"),
    "omega_meas_B": (3, "rad/s", "gyro measurement in B"),
    "B_meas_B": (3, "T", "magnetometer measurement in B"),
    "sigma_BN_meas": (3, "1", "star tracker measurement, MRP of B relative to N"),
    "gyro_bias_true_B": (3, "rad/s", "truth gyro bias in B (for evaluation)"),
    "B_B": (3, "T", "truth magnetic field in B (noise-free, for evaluation)"),
}

_DEFAULTS = dict(
    I_B=((0.055, 0.0, 0.0), (0.0, 0.055, 0.0), (0.0, 0.0, 0.017)),
    sigma_BN_0=(0.0, 0.0, 0.0), omega_BN_B_0=(0.05, -0.03, 0.02), random_attitude_0=False,
    gyro_noise_std=1e-4, gyro_bias_B=(0.0, 0.0, 0.0), gyro_bias_std=1e-3, gyro_rw_std=0.0,
    tam_noise_std=300e-9, tam_bias_B=(0.0, 0.0, 0.0), st_noise_std=math.radians(1.0 / 3600.0),
    seed=0, max_substep=0.5, max_substep_angle=0.05,
)


def _vector(name, value, size=3):
    arr = np.asarray(value, dtype=float).ravel()
    if arr.shape != (size,):
        raise ConfigError(f"{name} must have {size} components, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} has non-finite components {arr.tolist()}")
    return tuple(arr.tolist())


def _nonnegative(name, value):
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ConfigError(f"{name}={value} must be a finite number >= 0")
    return value


class AttitudeTruthCore(Stateful):
    """Truth attitude and sensors. Keywords as in ``_DEFAULTS`` (the paper's Scenario 2 values):

    ``I_B`` [kg m^2] (3, 3); ``sigma_BN_0`` [-]; ``omega_BN_B_0`` [rad/s]; ``random_attitude_0``:
    draw the initial attitude uniformly from the seed instead; ``gyro_noise_std`` [rad/s] per sample;
    ``gyro_bias_B`` [rad/s] fixed bias plus N(0, ``gyro_bias_std``^2) per axis; ``gyro_rw_std``
    [rad/s/sqrt(s)]; ``tam_noise_std`` [T]; ``tam_bias_B`` [T]; ``st_noise_std`` [rad] per axis;
    ``seed``; ``max_substep`` [s] and ``max_substep_angle`` [rad] of the RK4 integrator (a
    sub-step is at most that long and turns the body at most that far).
    """

    STATE = ("sigma", "omega", "bias", "rng", "values")

    def __init__(self, **params):
        unknown = set(params) - set(_DEFAULTS)
        if unknown:
            raise ConfigError(f"unknown AttitudeTruth parameter(s) {sorted(unknown)}; "
                              f"known: {sorted(_DEFAULTS)}")
        p = dict(_DEFAULTS, **params)
        self.body = RigidBody(p["I_B"], p["max_substep"], p["max_substep_angle"])
        self.gyro_noise_std = _nonnegative("gyro_noise_std", p["gyro_noise_std"])
        self.gyro_rw_std = _nonnegative("gyro_rw_std", p["gyro_rw_std"])
        self.tam_noise_std = _nonnegative("tam_noise_std", p["tam_noise_std"])
        self.st_noise_std = _nonnegative("st_noise_std", p["st_noise_std"])
        bias_std = _nonnegative("gyro_bias_std", p["gyro_bias_std"])
        self.tam_bias_B = _vector("tam_bias_B", p["tam_bias_B"])
        seed = p["seed"]
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ConfigError(f"seed={seed!r} must be an integer >= 0")
        self.rng = np.random.default_rng(int(seed))
        if p["random_attitude_0"]:
            sigma0 = random_mrp(self.rng)
        else:
            sigma0 = mrp_switch(np.array(_vector("sigma_BN_0", p["sigma_BN_0"])))
        self.sigma = tuple(float(v) for v in sigma0)
        self.omega = _vector("omega_BN_B_0", p["omega_BN_B_0"])
        drawn = self.rng.standard_normal(3)
        fixed = _vector("gyro_bias_B", p["gyro_bias_B"])
        self.bias = tuple(fixed[i] + bias_std * float(drawn[i]) for i in range(3))
        self.values = {name: [0.0] * size for name, (size, _, _) in OUTPUTS.items()}

    def sample(self, B_N, h=0.0):
        """Draw the sensor samples for the current state; ``h`` [s] is the time since the last sample
        (0 at the first). ``B_N`` [T] (3,): field in N. Returns ``self.values``."""
        require_finite("B_N", B_N)
        n = self.rng.standard_normal(12).tolist()
        if h > 0.0 and self.gyro_rw_std > 0.0:
            k = self.gyro_rw_std * math.sqrt(h)
            self.bias = (self.bias[0] + k * n[3], self.bias[1] + k * n[4], self.bias[2] + k * n[5])
        sigma, omega = self.sigma, self.omega
        out = self.values
        out["sigma_BN"] = list(sigma)
        out["omega_BN_B"] = list(omega)
        s1, s2, s3 = sigma
        ss = s1 * s1 + s2 * s2 + s3 * s3
        out["q_BN"] = [2 * s1 / (1 + ss), 2 * s2 / (1 + ss), 2 * s3 / (1 + ss), (1 - ss) / (1 + ss)]
        out["omega_meas_B"] = list(gyro_sample(omega, self.bias, self.gyro_noise_std, n[0:3]))
        meas, b_B = magnetometer_sample(sigma, B_N, self.tam_bias_B, self.tam_noise_std, n[6:9])
        out["B_meas_B"] = list(meas)
        out["B_B"] = list(b_B)
        out["sigma_BN_meas"] = list(star_tracker_sample(sigma, self.st_noise_std, n[9:12]))
        out["gyro_bias_true_B"] = list(self.bias)
        return out

    def step(self, h, B_N, torque_B=(0.0, 0.0, 0.0)):
        """Advance the truth by ``h`` [s] under ``torque_B`` [N m] (constant over the step), then
        sample the sensors with ``B_N`` [T] (the field at the end of the step). Returns the outputs."""
        require_finite("torque_B", torque_B)
        require_finite("B_N", B_N)
        if not (h > 0.0):
            raise ConfigError(f"step size {h} s must be > 0")
        self.sigma, self.omega = self.body.propagate(self.sigma, self.omega, torque_B, h)
        return self.sample(B_N, h)
