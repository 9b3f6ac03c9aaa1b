"""A user's own spacecraft dynamics, built with plain pythonfmu (not albedo-cosim's build), for the
master's tests: a rigid spin about body z at a fixed rate, and an optional fault."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class SpinDynamics(Fmi2Slave):
    author = "a user"
    description = "constant spin about z; the field output turns NaN after nan_after seconds"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.rate = 0.01
        self.nan_after = 1e9
        self.t = 0.0
        self.angle = 0.0
        self.sigma = [0.0, 0.0, 0.0]
        self.field = [2e-5, 0.0, 3e-5]
        self.register_variable(Real("rate", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable,
                                    description="[rad/s] spin rate about z"))
        self.register_variable(Real("nan_after", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable,
                                    description="[s] time after which field_N is NaN"))
        for i in range(3):
            self.register_variable(Real(f"sigma_BN[{i + 1}]", causality=Fmi2Causality.output,
                                        description="[1] attitude MRP",
                                        getter=lambda i=i: self.sigma[i]))
            self.register_variable(Real(f"field_N[{i + 1}]", causality=Fmi2Causality.output,
                                        description="[T] a field",
                                        getter=lambda i=i: self.field[i]))

    def _update(self):
        self.sigma = [0.0, 0.0, math.tan(self.angle / 4.0)]
        if self.t > self.nan_after:
            self.field = [float("nan"), 0.0, 3e-5]

    def exit_initialization_mode(self):
        self._update()

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        self.angle = (self.rate * self.t + math.pi) % (2 * math.pi) - math.pi
        self._update()
        return True
