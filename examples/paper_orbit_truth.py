"""The paper's Scenario 2 orbit and tumbling truth, as two FMUs wired by hand through FMPy.

    python examples/paper_orbit_truth.py [--fmus build/fmus] [--orbits 1]

OrbitEnvironment (730 km, 96.5 deg, from 2018-06-01 00:00 UTC) feeds its IGRF field B_N to
AttitudeTruth (I = diag(0.055, 0.055, 0.017) kg m^2, omega_0 = [0.05, -0.03, 0.02] rad/s, seeded
gyro and magnetometer). Time is t = k h from the integer step k. Prints a summary per orbit.
"""

import argparse
import math
from pathlib import Path

import numpy as np

from cosim.runtime.fmi import FmuInstance

ORBIT_S = 5940


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default="build/fmus", help="folder with the built FMUs")
    parser.add_argument("--orbits", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    folder = Path(args.fmus)
    h, steps = 1.0, int(round(args.orbits * ORBIT_S))
    vec = lambda name, n=3: [f"{name}[{i}]" for i in range(1, n + 1)]  # noqa: E731
    with FmuInstance(folder / "OrbitEnvironment.fmu", "orbit") as orbit, \
            FmuInstance(folder / "AttitudeTruth.fmu", "truth") as truth:
        truth.set({"seed": args.seed, "random_attitude_0": True})
        orbit.initialize(0.0, steps * h)
        truth.initialize(0.0, steps * h, enter_only=True)
        b_out, b_in = orbit.refs(vec("B_N")), truth.refs(vec("B_N"))
        truth.set_real(b_in, orbit.get_real(b_out))
        truth.exit_initialization()
        shadow_ref = orbit.refs(["shadow"])
        watch = truth.refs(vec("omega_BN_B") + vec("omega_meas_B") + vec("B_meas_B") + vec("B_B"))
        shadow, rows = [], []
        for k in range(steps):
            orbit.step(k * h, h)
            truth.set_real(b_in, orbit.get_real(b_out))
            truth.step(k * h, h)
            shadow.append(orbit.get_real(shadow_ref)[0])
            rows.append(truth.get_real(watch))
    rows = np.array(rows)
    inertia = np.diag([0.055, 0.055, 0.017])
    energy = 0.5 * np.einsum("ki,ij,kj->k", rows[:, 0:3], inertia, rows[:, 0:3])
    gyro_err = rows[:, 3:6] - rows[:, 0:3]
    tam_err = rows[:, 6:9] - rows[:, 9:12]
    print(f"{steps} steps of {h:g} s from 2018-06-01T00:00:00Z (seed {args.seed})")
    print(f"eclipse: {np.mean(np.array(shadow) == 0.0):.1%} of the time")
    print(f"|B| in body: {np.linalg.norm(rows[:, 9:12], axis=1).min() * 1e9:.0f} .. "
          f"{np.linalg.norm(rows[:, 9:12], axis=1).max() * 1e9:.0f} nT")
    print(f"rotational energy drift: {abs(energy[-1] / energy[0] - 1):.1e}")
    print(f"gyro error mean (bias) [mrad/s]: {np.round(gyro_err.mean(axis=0) * 1e3, 3).tolist()}")
    print(f"magnetometer noise 1-sigma [nT]: {np.round(tam_err.std(axis=0) * 1e9, 0).tolist()}")
    print(f"final body rate [rad/s]: {np.round(rows[-1, 0:3], 4).tolist()}, "
          f"|omega| {math.sqrt(rows[-1, 0:3] @ rows[-1, 0:3]):.4f}")


if __name__ == "__main__":
    main()
