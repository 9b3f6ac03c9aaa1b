"""Rigid-body attitude dynamics: Euler's equations with a full inertia tensor and MRP kinematics.

State x = (sigma_BN, omega_BN_B): MRP [-] and body rate [rad/s] in B. Equations:

    I omega_dot = -omega x (I omega) + torque_B                 (Euler)
    sigma_dot   = 1/4 [(1 - s^2) I + 2 [sigma x] + 2 sigma sigma^T] omega   (MRP kinematics)

integrated with classical RK4; a step of length h is split into n equal sub-steps, the more of

    ceil(h / max_substep)  and  ceil(w h / max_angle),  w = |omega| + |I^-1 torque| h,

so that the body turns at most ``max_angle`` (0.05 rad) in a sub-step at any rate: the attitude
error then stays below 1e-7 rad per radian turned (measured against sub-steps ten times shorter:
median 1e-9 to 2e-8, at most 5e-8, from 0.06 to 1000 rad/s; tests/test_truth.py), where the fixed
0.5 s sub-step it replaced was up to 1.7 deg off after one 1 s step at 3 rad/s, 17 deg at 5,
175 deg at 10, and diverged at 100 (examples/truth_rate_accuracy.py). At the paper's rates
(|omega| = 0.06 rad/s, 1 s steps) n is 2, as before, to the bit. A step that would need more than
``max_substeps`` (100000) sub-steps, or whose result is not finite, is refused with the reason.
sigma is switched to its shadow set after each sub-step when |sigma| > 1.
The derivative is written in scalar arithmetic: for 3-vectors that is several times faster in
CPython than numpy's per-call overhead.
"""

import math

import numpy as np

from ..common.errors import ConfigError, StepError


def validate_inertia(I_B, name="I_B"):
    """Return the (3, 3) inertia [kg m^2] as a float array; raise :class:`ConfigError` if it is not
    symmetric positive definite or violates the triangle inequality of principal moments."""
    inertia = np.asarray(I_B, dtype=float)
    if inertia.shape != (3, 3):
        raise ConfigError(f"{name} must be a 3x3 matrix, got shape {inertia.shape}")
    if not np.all(np.isfinite(inertia)):
        raise ConfigError(f"{name} has non-finite entries: {inertia.tolist()}")
    scale = max(np.abs(inertia).max(), 1e-300)
    if np.abs(inertia - inertia.T).max() > 1e-12 * scale:
        raise ConfigError(f"{name} is not symmetric: {inertia.tolist()} "
                          "(I_B[i,j] must equal I_B[j,i])")
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        raise ConfigError(f"{name} is not positive definite: principal moments {moments.tolist()} "
                          "kg m^2 (all must be > 0)")
    if moments[0] + moments[1] < moments[2] * (1.0 - 1e-12):
        raise ConfigError(f"{name} violates the triangle inequality of a rigid body: principal "
                          f"moments {moments.tolist()} kg m^2 (the two smallest must sum to at "
                          "least the largest)")
    return inertia


class RigidBody:
    """Torque-driven rigid body. ``RigidBody(I_B, max_substep=0.5, max_angle=0.05,
    max_substeps=100000)``: inertia [kg m^2]; the longest sub-step [s]; the largest rotation in a
    sub-step [rad]; the most sub-steps a step may take."""

    def __init__(self, I_B, max_substep=0.5, max_angle=0.05, max_substeps=100_000):
        self.I_B = validate_inertia(I_B)
        if not (max_substep > 0.0 and math.isfinite(max_substep)):
            raise ConfigError(f"max_substep={max_substep} must be a positive number of seconds")
        if not (0.0 < max_angle <= 1.0):
            raise ConfigError(f"max_substep_angle={max_angle} must be in (0, 1] rad")
        self.max_substep = float(max_substep)
        self.max_angle = float(max_angle)
        self.max_substeps = int(max_substeps)
        inv = np.linalg.inv(self.I_B)
        self._I = tuple(self.I_B.ravel().tolist())
        self._Iinv = tuple(inv.ravel().tolist())

    def derivative(self, sigma, omega, torque):
        """(sigma_dot [1/s], omega_dot [rad/s^2]) as two 3-tuples, for 3-sequences of floats."""
        s1, s2, s3 = sigma
        w1, w2, w3 = omega
        t1, t2, t3 = torque
        a11, a12, a13, a21, a22, a23, a31, a32, a33 = self._I
        b11, b12, b13, b21, b22, b23, b31, b32, b33 = self._Iinv
        h1 = a11 * w1 + a12 * w2 + a13 * w3
        h2 = a21 * w1 + a22 * w2 + a23 * w3
        h3 = a31 * w1 + a32 * w2 + a33 * w3
        r1 = t1 - (w2 * h3 - w3 * h2)
        r2 = t2 - (w3 * h1 - w1 * h3)
        r3 = t3 - (w1 * h2 - w2 * h1)
        ss = s1 * s1 + s2 * s2 + s3 * s3
        sw = s1 * w1 + s2 * w2 + s3 * w3
        c = 1.0 - ss
        return ((0.25 * (c * w1 + 2.0 * (s2 * w3 - s3 * w2) + 2.0 * s1 * sw),
                 0.25 * (c * w2 + 2.0 * (s3 * w1 - s1 * w3) + 2.0 * s2 * sw),
                 0.25 * (c * w3 + 2.0 * (s1 * w2 - s2 * w1) + 2.0 * s3 * sw)),
                (b11 * r1 + b12 * r2 + b13 * r3,
                 b21 * r1 + b22 * r2 + b23 * r3,
                 b31 * r1 + b32 * r2 + b33 * r3))

    def propagate(self, sigma, omega, torque, h):
        """Advance the state by ``h`` [s] under a constant ``torque`` [N m] in B.

        ``sigma`` [-], ``omega`` [rad/s]: 3-sequences. Returns (sigma, omega) as 3-tuples of floats,
        sigma switched to |sigma| <= 1.
        """
        n = self.substeps(omega, torque, h)
        dt = h / n
        half = 0.5 * dt
        sixth = dt / 6.0
        s1, s2, s3 = sigma
        w1, w2, w3 = omega
        f = self.derivative
        for _ in range(n):
            (a1, a2, a3), (b1, b2, b3) = f((s1, s2, s3), (w1, w2, w3), torque)
            (c1, c2, c3), (d1, d2, d3) = f((s1 + half * a1, s2 + half * a2, s3 + half * a3),
                                           (w1 + half * b1, w2 + half * b2, w3 + half * b3), torque)
            (e1, e2, e3), (g1, g2, g3) = f((s1 + half * c1, s2 + half * c2, s3 + half * c3),
                                           (w1 + half * d1, w2 + half * d2, w3 + half * d3), torque)
            (k1, k2, k3), (m1, m2, m3) = f((s1 + dt * e1, s2 + dt * e2, s3 + dt * e3),
                                           (w1 + dt * g1, w2 + dt * g2, w3 + dt * g3), torque)
            s1 += sixth * (a1 + 2.0 * (c1 + e1) + k1)
            s2 += sixth * (a2 + 2.0 * (c2 + e2) + k2)
            s3 += sixth * (a3 + 2.0 * (c3 + e3) + k3)
            w1 += sixth * (b1 + 2.0 * (d1 + g1) + m1)
            w2 += sixth * (b2 + 2.0 * (d2 + g2) + m2)
            w3 += sixth * (b3 + 2.0 * (d3 + g3) + m3)
            ss = s1 * s1 + s2 * s2 + s3 * s3
            if ss > 1.0:
                s1, s2, s3 = -s1 / ss, -s2 / ss, -s3 / ss
        if not math.isfinite(ss + w1 + w2 + w3):
            raise StepError(f"the attitude integration diverged in a step of {h:g} s from "
                            f"omega_BN_B = {[float(w) for w in omega]} rad/s")
        return (s1, s2, s3), (w1, w2, w3)

    def substeps(self, omega, torque, h):
        """The number of RK4 sub-steps for a step of ``h`` [s] from ``omega`` [rad/s] under
        ``torque`` [N m] (see the module's docstring); StepError above ``max_substeps``."""
        w1, w2, w3 = omega
        t1, t2, t3 = torque
        b11, b12, b13, b21, b22, b23, b31, b32, b33 = self._Iinv
        a1 = b11 * t1 + b12 * t2 + b13 * t3
        a2 = b21 * t1 + b22 * t2 + b23 * t3
        a3 = b31 * t1 + b32 * t2 + b33 * t3
        rate = math.sqrt(w1 * w1 + w2 * w2 + w3 * w3) + math.sqrt(a1 * a1 + a2 * a2 + a3 * a3) * h
        if not math.isfinite(rate):
            raise StepError(f"the body rate is not finite (omega_BN_B = {list(omega)} rad/s)")
        n = max(1, math.ceil(h / self.max_substep - 1e-9),
                math.ceil(rate * h / self.max_angle - 1e-9))
        if n > self.max_substeps:
            raise StepError(f"|omega_BN_B| up to {rate:.4g} rad/s turns the body {rate * h:.4g} "
                            f"rad in a step of {h:g} s; at most {self.max_angle:g} rad per RK4 "
                            f"sub-step that takes {n} sub-steps, more than the limit of "
                            f"{self.max_substeps}: use a shorter step_size")
        return n

    def energy(self, omega):
        """[J] rotational kinetic energy 1/2 omega^T I omega for ``omega`` [rad/s] (3,)."""
        w = np.asarray(omega, dtype=float)
        return 0.5 * float(w @ self.I_B @ w)

    def momentum_B(self, omega):
        """[N m s] (3,) angular momentum I omega in B."""
        return self.I_B @ np.asarray(omega, dtype=float)
