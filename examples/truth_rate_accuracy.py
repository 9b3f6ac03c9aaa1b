"""The truth attitude integrator at high rates: the sub-step that follows |omega| against the
fixed 0.5 s sub-step it replaced, both against RK4 with sub-steps of 0.005 rad.

For each rate: the attitude error after one 1 s step from a random attitude about a random axis
(the full inertia tensor of tests/test_truth.py), the largest of 6 draws, in rad and per radian
turned; nan where the fixed sub-step diverged. Run: python examples/truth_rate_accuracy.py
"""

import math

import numpy as np

from fmus.common import attitude as att
from fmus.common.errors import StepError
from fmus.orbit_env.rigid_body import RigidBody

INERTIA = np.array([[0.055, 0.001, 0.002], [0.001, 0.050, 0.0005], [0.002, 0.0005, 0.017]])


class FixedSubstep(RigidBody):
    """The integrator before issue 21: ceil(h / 0.5 s) sub-steps whatever the rate."""

    def substeps(self, omega, torque, h):
        return max(1, math.ceil(h / self.max_substep - 1e-9))


def worst_error(body, rate, rng, draws=6):
    """The largest attitude error [rad] of ``body`` after one 1 s step (nan once it diverges)."""
    fine = RigidBody(INERTIA, max_angle=0.005, max_substeps=10**7)
    worst = 0.0
    for _ in range(draws):
        axis = rng.normal(size=3)
        omega = tuple(rate * axis / np.linalg.norm(axis))
        sigma0 = tuple(att.random_mrp(rng))
        try:
            with np.errstate(all="ignore"):
                a, _ = body.propagate(sigma0, omega, (0.0, 0.0, 0.0), 1.0)
        except StepError:                       # diverged (the integrator says so now)
            return float("nan")
        b, _ = fine.propagate(sigma0, omega, (0.0, 0.0, 0.0), 1.0)
        worst = max(worst, att.mrp_angle(att.mrp_relative(np.array(a), np.array(b))))
    return worst


def main():
    print("rate [rad/s]  sub-steps  error, fixed 0.5 s [deg]  error, following |omega| [rad]"
          "  per radian turned")
    for rate in (0.06, 0.3, 1.0, 3.0, 5.0, 10.0, 100.0, 1000.0):
        new = RigidBody(INERTIA)
        n = new.substeps((rate, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)
        old = worst_error(FixedSubstep(INERTIA), rate, np.random.default_rng(1))
        err = worst_error(new, rate, np.random.default_rng(1))
        print(f"{rate:12g}  {n:9d}  {math.degrees(old):24.3g}  {err:30.2e}  {err / rate:17.1e}")


if __name__ == "__main__":
    main()
