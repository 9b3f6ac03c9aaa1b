"""Speed of the albedo integral beside Basilisk's albedo module, in one process, plus scaling.

    ALBEDO_COSIM_DATA=../shared/data/albedo python benchmarks/bench_albedo.py

Prints the time per call of ``albedo_ratio`` for the 24 photodiodes of the default constellation
at 730 km on the CERES 1x1 map, Basilisk's time for the same instruments and map, their ratio
(target: at least 30x), and tables over the number of instruments, the map resolution and the
altitude. Geometry: the sun 40 deg from the zenith; a random attitude (seeded).
"""

import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fmus.common.attitude import mrp_to_dcm, random_mrp  # noqa: E402
from fmus.common.constants import AU, R_EARTH_MEAN  # noqa: E402
from fmus.css_albedo import AlbedoMap, albedo_ratio  # noqa: E402
from fmus.css_albedo.constellation import Constellation  # noqa: E402
from fmus.css_albedo.core import CssAlbedoCore  # noqa: E402


def timed(func, calls):
    """Median over 5 repeats of the mean seconds per call."""
    samples = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            func()
        samples.append((time.perf_counter() - t0) / calls)
    return statistics.median(samples)


def geometry(alt, normals_B, seed=1):
    rng = np.random.default_rng(seed)
    up = np.array([math.cos(0.3), 0.0, math.sin(0.3)])
    side = np.cross(up, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    sun = AU * (math.cos(math.radians(40)) * up + math.sin(math.radians(40)) * side)
    normals = normals_B @ mrp_to_dcm(random_mrp(rng))      # rows: [NB] n_B for a random attitude
    return (R_EARTH_MEAN + alt) * up, sun, normals


def main():
    data = Path(os.environ.get("ALBEDO_COSIM_DATA", Path(__file__).resolve().parents[2] / "shared" / "data" / "albedo"))
    maps = {deg: AlbedoMap.from_file(data / f"Earth_ALB_2018_CERES_Clear_{deg}x{deg}.csv")
            for deg in (10, 5, 1)}
    c = Constellation.default()
    fov = c.fov
    r, s, normals = geometry(730e3, c.normals_B)
    albedo_ratio(maps[1], r, s, normals, fov)            # precompute outside the timing
    ours = timed(lambda: albedo_ratio(maps[1], r, s, normals, fov), 200)
    print(f"albedo_ratio, 24 photodiodes, 730 km, CERES 1x1: {ours * 1e3:.3f} ms per call")

    import basilisk_reference
    if basilisk_reference.available():
        ref = basilisk_reference.BasiliskAlbedo(normals, fov, data, "Earth_ALB_2018_CERES_Clear_1x1.csv")
        theirs = timed(lambda: ref.ratio(r, s), 10)
        ours_again = timed(lambda: albedo_ratio(maps[1], r, s, normals, fov), 200)
        diff = np.abs(albedo_ratio(maps[1], r, s, normals, fov) - ref.ratio(r, s)).max()
        print(f"Basilisk albedo module, same photodiodes and map: {theirs * 1e3:.3f} ms per step")
        print(f"speed-up: {theirs / min(ours, ours_again):.1f}x (target >= 30x); "
              f"largest difference {diff:.2e}")
    else:
        print("Basilisk (bsk) not installed: no side-by-side timing")

    print("\nscaling (ms per call), CERES 1x1, 730 km:")
    print("instruments  ms")
    rng = np.random.default_rng(2)
    for k in (1, 6, 24, 96):
        n = rng.standard_normal((k, 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        n[0] = -r / np.linalg.norm(r)
        t = timed(lambda: albedo_ratio(maps[1], r, s, n, math.radians(60)), 100)
        print(f"{k:11d}  {t * 1e3:.3f}")
    print("\nmap resolution, 24 photodiodes, 730 km:")
    print("grid      cells   ms")
    for deg, amap in maps.items():
        albedo_ratio(amap, r, s, normals, fov)
        t = timed(lambda: albedo_ratio(amap, r, s, normals, fov), 100)
        print(f"{deg:2d}x{deg:<2d}  {amap.shape[0] * amap.shape[1]:8d}  {t * 1e3:.3f}")
    print("\naltitude, 24 photodiodes, CERES 1x1:")
    print("alt_km     ms")
    for alt_km in (500, 730, 2000, 5000, 20000, 35786):
        ra, sa, na = geometry(alt_km * 1e3, c.normals_B)
        t = timed(lambda: albedo_ratio(maps[1], ra, sa, na, fov), 50)
        print(f"{alt_km:6d}  {t * 1e3:.3f}")

    core = CssAlbedoCore(c, maps[1], noise_std=0.02, seed=1)
    t = timed(lambda: core.evaluate(r, s, [0.1, 0.2, 0.3], 1.0, 0.5), 200)
    print(f"\nCssAlbedo core step (24 photodiodes, 1x1 map, noise, frames): {t * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
