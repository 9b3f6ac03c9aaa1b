"""AttitudeTruth FMU: rigid-body truth attitude with gyro, magnetometer and star tracker.

The slave only maps variables; the physics is in :mod:`fmus.orbit_env.truth`.
"""

from fmus.orbit_env.truth import _DEFAULTS, OUTPUTS, AttitudeTruthCore
from fmus.slavekit import CoreSlave

_PARAMS = {
    # name: (unit, description)
    "I_B": ("kg.m2", "inertia tensor about the centre of mass, in B"),
    "sigma_BN_0": ("1", "initial attitude MRP of B relative to N"),
    "omega_BN_B_0": ("rad/s", "initial body rate in B"),
    "random_attitude_0": ("", "draw the initial attitude uniformly at random from the seed"),
    "gyro_noise_std": ("rad/s", "gyro white noise, 1 sigma per axis and sample"),
    "gyro_bias_B": ("rad/s", "fixed part of the gyro bias in B"),
    "gyro_bias_std": ("rad/s", "1 sigma of the per-axis gyro bias drawn from the seed"),
    "gyro_rw_std": ("rad/s/s0.5", "gyro bias random walk density (0: constant bias)"),
    "tam_noise_std": ("T", "magnetometer white noise, 1 sigma per axis"),
    "tam_bias_B": ("T", "magnetometer bias in B"),
    "st_noise_std": ("rad", "star tracker noise, 1 sigma rotation per axis"),
    "seed": ("", "seed of the sensor noise and of the drawn initial values"),
    "max_substep": ("s", "largest RK4 sub-step of the attitude integration"),
    "max_substep_angle": ("rad", "largest rotation of the body in one RK4 sub-step (the sub-step "
                                 "follows the rate: below 1e-7 rad of error per radian turned)"),
}

#: declared ranges (min, max) of the scalar parameters; the core checks them again
_RANGES = {"gyro_noise_std": (0.0, None), "gyro_bias_std": (0.0, None), "gyro_rw_std": (0.0, None),
           "tam_noise_std": (0.0, None), "st_noise_std": (0.0, None), "seed": (0, None),
           "max_substep": (0.0, None), "max_substep_angle": (0.0, 1.0)}


class AttitudeTruth(CoreSlave):
    """Truth attitude of a rigid spacecraft and its attitude sensors."""

    description = ("Rigid-body attitude (Euler's equations, MRP kinematics, RK4) with a seeded "
                   "gyro, three-axis magnetometer and star tracker")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, default in _DEFAULTS.items():
            unit, text = _PARAMS[name]
            if isinstance(default, tuple):
                shape = (3, 3) if isinstance(default[0], tuple) else (len(default),)
                self.add_param(name, default, unit, text, shape=shape)
            else:
                low, high = _RANGES.get(name, (None, None))
                self.add_param(name, default, unit, text, minimum=low, maximum=high)
        self.add_input("B_N", 3, "T", "magnetic field at the spacecraft in N")
        self.add_input("torque_B", 3, "N.m", "external torque on the spacecraft in B")
        for name, (size, unit, text) in OUTPUTS.items():
            self.add_output(name, size, unit, text)

    def make_core(self):
        return AttitudeTruthCore(**self.params)

    def initial_outputs(self):
        self.publish(self.core.sample(self.inputs["B_N"]))

    def step_outputs(self, t_end, step_size):
        self.publish(self.core.step(step_size, self.inputs["B_N"], self.inputs["torque_B"]))
