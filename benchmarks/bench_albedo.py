"""Speed of the albedo integral beside Basilisk's albedo module, in one process, plus scaling.

    ALBEDO_COSIM_DATA=DIR python benchmarks/bench_albedo.py [--baseline CHECKOUT]

Prints the time per call of ``albedo_ratio`` for the 24 photodiodes of the default constellation
at 730 km on the CERES 1x1 map (best and median of 11 repeats), of the integrator's own call (what
the CSS core calls, without the input checks), of the same sum cell by cell
(``tests/albedo_cell_sum.py``, the definition it equals to 1e-12), Basilisk's time for the same
instruments and map, their ratio (target: at least 30x), and tables over the number of
instruments, the map resolution and the altitude; then the CSS core's step, and the integral along
one orbit of the paper's scenarios (day, night and the sunlit north polar pass). Geometry: the sun
40 deg from the zenith; a random attitude (seeded).

``--baseline CHECKOUT``: another checkout's integrator (its ``fmus`` package, imported under a
private name from a copy) timed in the same process on the same calls, each repeat alternating
with this checkout's, so that both see the same load: the integrator's call and the orbit's
consecutive steps, with the ratio this / baseline.
"""

import argparse
import importlib
import math
import os
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fmus.common.attitude import mrp_to_dcm, random_mrp  # noqa: E402
from fmus.common.constants import AU, R_EARTH_MEAN  # noqa: E402
from fmus.common.earth import dcm_EN  # noqa: E402
from fmus.css_albedo import AlbedoMap, albedo_ratio  # noqa: E402
from fmus.css_albedo.constellation import Constellation  # noqa: E402
from fmus.css_albedo.core import CssAlbedoCore  # noqa: E402
from fmus.orbit_env.environment import OrbitEnvironmentCore  # noqa: E402
from timing import alternating, baseline_copy, per_step_spread  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from albedo_cell_sum import cell_sum  # noqa: E402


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


def orbit_calls(normals_B, times, seed=3):
    """[(r_E, s_E, normals_E)] along the paper scenarios' orbit (2018-06-01, 730 km, 96.5 deg) at
    ``times`` [s], a random attitude each (seeded)."""
    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    rng = np.random.default_rng(seed)
    calls = []
    for t in times:
        v = env.evaluate(float(t))
        dcm = dcm_EN(v["gmst"][0])
        normals_E = normals_B @ (dcm @ mrp_to_dcm(random_mrp(rng)).T).T
        calls.append((dcm @ np.array(v["r_BN_N"]), dcm @ np.array(v["r_SN_N"]), normals_E))
    return calls


def per_call(integrators, calls, cos_fov, repeats=3):
    """Per integrator [ms] (calls,): each call's best of ``repeats``; the integrators' repeats
    alternate, each going through the calls in their order (consecutive steps as in a run)."""
    spent = {id(i): [] for i in integrators}
    for _ in range(repeats):
        for integrator in integrators:
            for r_E, s_E, n_E in calls:
                t0 = time.perf_counter()
                integrator.ratio(r_E, s_E, n_E, cos_fov)
                spent[id(integrator)].append(time.perf_counter() - t0)
    return [np.array(spent[id(i)]).reshape(repeats, -1).min(axis=0) * 1e3 for i in integrators]


def describe(ms):
    return (f"mean {ms.mean():.3f} ms, p50 {np.median(ms):.3f}, p90 {np.percentile(ms, 90):.3f}, "
            f"max {ms.max():.3f}")


def against_baseline(checkout, r, s, normals, fov, data, c):
    """This checkout's integrator beside ``checkout``'s, alternating, on the same calls."""
    pkg, folder = baseline_copy(checkout, "bench_albedo_")
    try:
        base_map = importlib.import_module("fmus_baseline.css_albedo").AlbedoMap.from_file(
            data / "Earth_ALB_2018_CERES_Clear_1x1.csv")
        ours_map = AlbedoMap.from_file(data / "Earth_ALB_2018_CERES_Clear_1x1.csv")
        ours, base = ours_map.integrator(R_EARTH_MEAN), base_map.integrator(R_EARTH_MEAN)
        cos_fov = np.cos(fov)
        print(f"\nbeside the baseline {checkout} (its integrator, the same calls, alternating):")
        mine, theirs = alternating(lambda k: ours.ratio(r, s, normals, cos_fov),
                                   lambda k: base.ratio(r, s, normals, cos_fov), 300)
        print(f"  the integrator's call: this {mine[0] / 1e3:.3f} ms (median {mine[1] / 1e3:.3f}), "
              f"baseline {theirs[0] / 1e3:.3f} (median {theirs[1] / 1e3:.3f}); this / baseline "
              f"{mine[0] / theirs[0]:.2f} (best), {mine[1] / theirs[1]:.2f} (median)")
        calls = orbit_calls(c.normals_B, range(0, 1200))
        worst = 0.0
        for r_E, s_E, n_E in calls:
            a, b = ours.ratio(r_E, s_E, n_E, cos_fov), base.ratio(r_E, s_E, n_E, cos_fov)
            worst = max(worst, float((np.abs(a - b) / np.where(b == 0.0, 1.0, np.abs(b))).max()))
        mine, theirs = per_call([ours, base], calls, cos_fov)
        print(f"  the first 1200 consecutive 1-s steps of the orbit (best of 3 a call): this "
              f"{describe(mine)}")
        print(f"  baseline {describe(theirs)}; this / baseline {mine.mean() / theirs.mean():.2f} "
              f"(mean); largest relative difference {worst:.1e}")
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="another checkout (its integrator is timed too)")
    args = parser.parse_args()
    data = Path(os.environ.get("ALBEDO_COSIM_DATA", Path(__file__).resolve().parents[2] / "shared" / "data" / "albedo"))
    maps = {deg: AlbedoMap.from_file(data / f"Earth_ALB_2018_CERES_Clear_{deg}x{deg}.csv")
            for deg in (10, 5, 1)}
    c = Constellation.default()
    fov = c.fov
    r, s, normals = geometry(730e3, c.normals_B)
    albedo_ratio(maps[1], r, s, normals, fov)            # precompute outside the timing
    best, median = per_step_spread(lambda k: albedo_ratio(maps[1], r, s, normals, fov), 300)
    ours = best * 1e-6
    print(f"albedo_ratio, 24 photodiodes, 730 km, CERES 1x1: {best / 1e3:.3f} ms per call "
          f"(median {median / 1e3:.3f})")
    integrator, cos_fov = maps[1].integrator(R_EARTH_MEAN), np.cos(fov)
    best_i, median_i = per_step_spread(lambda k: integrator.ratio(r, s, normals, cos_fov), 300)
    print(f"  the integrator's call (no input checks): {best_i / 1e3:.3f} ms "
          f"(median {median_i / 1e3:.3f})")
    cells = timed(lambda: cell_sum(maps[1], r, s, normals, fov, R_EARTH_MEAN), 5)
    print(f"  the same sum cell by cell: {cells * 1e3:.2f} ms, {cells / ours:.0f}x longer")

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
    r_list, s_list = r.tolist(), s.tolist()
    best, median = per_step_spread(lambda k: core.evaluate(r_list, s_list, [0.1, 0.2, 0.3], 1.0,
                                                           0.5), 300)
    print(f"\nCssAlbedo core step (24 photodiodes, 1x1 map, noise, frames): {best / 1e3:.3f} ms "
          f"(median {median / 1e3:.3f})")
    # along one orbit of the paper's scenarios (2018-06-01, 730 km, 96.5 deg: the north polar
    # pass in the sun, where the 1x1 grid's cells are densest), a random attitude each step
    calls = orbit_calls(c.normals_B, range(0, 5940, 10))
    spent = per_call([integrator], calls, cos_fov)[0]
    print(f"along one orbit of paper-attitude-ar, every 10th step ({len(calls)} calls, best of 3 "
          f"each): {describe(spent)}")
    spent = per_call([integrator], orbit_calls(c.normals_B, range(0, 1200)), cos_fov)[0]
    print(f"the first 1200 consecutive 1-s steps of that orbit (best of 3 each): {describe(spent)}")
    if args.baseline:
        against_baseline(os.path.abspath(args.baseline), r, s, normals, fov, data, c)


if __name__ == "__main__":
    main()
