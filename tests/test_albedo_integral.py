"""The albedo integral: an exact quadrature, physical properties, Basilisk as an independent check,
the fast sum against the cell-by-cell sum (its definition) to 1e-12."""

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy.integrate import quad

from conftest import ALBEDO_DATA
from fmus.common.constants import AU, R_EARTH_MEAN
from fmus.css_albedo import AlbedoIntegrator, AlbedoMap, GeometryError, albedo_ratio

import basilisk_reference
from albedo_cell_sum import cell_sum

CONSTANT = AlbedoMap.constant(0.3)
NADIR = np.array([[-1.0, 0.0, 0.0]])
SUN_X = np.array([AU, 0.0, 0.0])


def exact_sun_overhead_nadir(albedo, alt, radius=R_EARTH_MEAN):
    """Eq. 3 for a uniform sphere, the sun at the sub-spacecraft point and a nadir instrument with
    a 90 deg field of view: a one-dimensional integral over the angle t from the sub-point."""
    R, r = radius, radius + alt

    def integrand(t):
        d2 = R * R + r * r - 2 * R * r * math.cos(t)
        cell = np.array([R * math.cos(t), R * math.sin(t), 0.0])
        to_sun = SUN_X - cell
        cos_sun = to_sun @ np.array([math.cos(t), math.sin(t), 0.0]) / np.linalg.norm(to_sun)
        return (albedo / math.pi * cos_sun * (r * math.cos(t) - R) * (r - R * math.cos(t)) / d2 ** 2
                * 2 * math.pi * R * R * math.sin(t))
    return quad(integrand, 0.0, math.acos(R / r), epsabs=1e-15, limit=400)[0]


@pytest.mark.parametrize("alt", [500e3, 730e3, 2000e3, 20000e3])
def test_uniform_sphere_matches_the_exact_integral(alt):
    r = np.array([R_EARTH_MEAN + alt, 0.0, 0.0])
    ours = albedo_ratio(CONSTANT, r, SUN_X, NADIR, math.radians(90))[0]
    exact = exact_sun_overhead_nadir(0.3, alt)
    assert abs(ours / exact - 1) < 1e-4, (alt, ours, exact)


def test_zero_when_facing_away_and_at_night():
    r = np.array([R_EARTH_MEAN + 730e3, 0.0, 0.0])
    assert albedo_ratio(CONSTANT, r, SUN_X, [[1.0, 0, 0]], math.radians(60))[0] == 0.0
    assert albedo_ratio(CONSTANT, r, -SUN_X, NADIR, math.radians(60))[0] == 0.0
    # just past the terminator some sunlit ground is still in view, deep in the night none
    dusk = albedo_ratio(CONSTANT, r, AU * np.array([0.0, 1.0, 0.0]), NADIR, math.radians(89))[0]
    deep = albedo_ratio(CONSTANT, r, AU * np.array([-0.9, math.sqrt(1 - 0.81), 0.0]), NADIR,
                        math.radians(89))[0]
    assert dusk > 1e-3 and deep == 0.0


def test_inverse_square_fall_off_at_high_altitude():
    def r2_ratio(r_norm):
        r = np.array([r_norm, 0.0, 0.0])
        return albedo_ratio(CONSTANT, r, SUN_X, NADIR, math.radians(90))[0] * r_norm ** 2
    # far away the fully lit sphere is a point source of a Lambert sphere at full phase:
    # E / F = (2/3) alpha (R / r)^2; the approach is of order R / r
    limit = 2.0 / 3.0 * 0.3 * R_EARTH_MEAN ** 2
    near, far, farther = r2_ratio(1e8), r2_ratio(1e9), r2_ratio(2e9)
    assert abs(far / limit - 1) < 0.02 and abs(farther / limit - 1) < abs(far / limit - 1) + 1e-3
    assert abs(near / limit - 1) > abs(far / limit - 1)
    # inverse square between 1e9 m and 2e9 m
    assert abs(farther / far - 1) < 0.01


def test_rotational_symmetry_with_a_constant_map():
    rng = np.random.default_rng(8)
    base_r = np.array([R_EARTH_MEAN + 1000e3, 0.0, 0.0])
    base_s = AU * np.array([math.cos(0.6), math.sin(0.6), 0.0])
    base_n = np.array([[-1.0, 0, 0], [-math.cos(0.5), math.sin(0.5), 0.0], [-0.8, 0.0, 0.6]])
    ref = albedo_ratio(CONSTANT, base_r, base_s, base_n, math.radians(70))
    from scipy.spatial.transform import Rotation
    for rot in Rotation.random(5, random_state=rng):
        m = rot.as_matrix()
        got = albedo_ratio(CONSTANT, m @ base_r, m @ base_s, base_n @ m.T, math.radians(70))
        # only the grid breaks the symmetry: cell-centre tests at the cap and FOV edges
        assert np.allclose(got, ref, rtol=3e-3), (got, ref)


def test_narrower_field_sees_less_and_the_map_scales_linearly():
    r = np.array([R_EARTH_MEAN + 730e3, 0.0, 0.0])
    wide, narrow = (albedo_ratio(CONSTANT, r, SUN_X, NADIR, math.radians(f))[0] for f in (80, 20))
    assert 0 < narrow < wide
    double = albedo_ratio(AlbedoMap.constant(0.6), r, SUN_X, NADIR, math.radians(80))[0]
    assert double == pytest.approx(2 * wide, rel=1e-12)


@pytest.mark.parametrize("normals, fov, words", [
    ([[1.0, 1.0, 0.0]], 1.0, r"nHat\[0\].*norm 1.41421"),
    ([[0.0, 0.0, 0.0]], 1.0, "zero is not allowed"),
    ([[1.0, 0.0]], 1.0, r"shape \(k, 3\)"),
    ([[1.0, 0.0, 0.0]], 0.0, r"fov\[0\] = 0.0 rad is outside \(0, pi\]"),
    ([[1.0, 0.0, 0.0]], 3.5, r"outside \(0, pi\]"),
])
def test_bad_instruments_are_refused(normals, fov, words):
    with pytest.raises(GeometryError, match=words):
        albedo_ratio(CONSTANT, [7e6, 0, 0], SUN_X, normals, fov)


def test_spacecraft_inside_the_planet_is_refused():
    with pytest.raises(GeometryError, match="inside the planet"):
        albedo_ratio(CONSTANT, [6e6, 0, 0], SUN_X, NADIR, 1.0)
    with pytest.raises(GeometryError, match="finite 3-vectors"):
        albedo_ratio(CONSTANT, [np.nan, 0, 0], SUN_X, NADIR, 1.0)


def _place(rng, lowest, highest, sun_max_deg):
    """(zenith, r_sc, r_sun): an altitude drawn log-uniform in [lowest, highest] [m], a random
    direction, the sun up to ``sun_max_deg`` from the zenith."""
    alt = float(np.exp(rng.uniform(math.log(lowest), math.log(highest))))
    up = rng.standard_normal(3)
    up /= np.linalg.norm(up)
    side = np.cross(up, rng.standard_normal(3))
    side /= np.linalg.norm(side)
    sun_angle = math.radians(rng.uniform(0, sun_max_deg))
    return up, (R_EARTH_MEAN + alt) * up, AU * (math.cos(sun_angle) * up + math.sin(sun_angle) * side)


def _geometries(seed, count):
    """(r_sc, r_sun, normals) over altitudes 500-20,000 km, sun angles 0-130 deg from the zenith
    (day, terminator and night), instruments from nadir through oblique to beyond the limb."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        up, r, sun = _place(rng, 500e3, 20000e3, 130)
        normals = []
        for tilt in (0.0, 30.0, 60.0, 80.0, 100.0):
            p = np.cross(up, rng.standard_normal(3))
            p /= np.linalg.norm(p)
            normals.append(-math.cos(math.radians(tilt)) * up + math.sin(math.radians(tilt)) * p)
        out.append((r, sun, np.array(normals)))
    return out


@pytest.mark.skipif(not basilisk_reference.available(), reason="Basilisk (bsk) is not installed")
def _narrow_low_cases(seed, count):
    """Narrow fields of view (0.5-15 deg) near nadir from 200-800 km: blocks of cells that look
    wider than the field of view, or hold the spacecraft in their ball."""
    rng = np.random.default_rng(seed)
    out = []
    for r, s, normals, _ in _cases(seed, count):
        up = r / np.linalg.norm(r)
        r = (R_EARTH_MEAN + rng.uniform(200e3, 800e3)) * up
        s = AU * (up + rng.uniform(0.0, 1.0) * np.cross(up, normals[0]))
        s *= AU / np.linalg.norm(s)
        normals = -up + 0.15 * rng.standard_normal((24, 3))
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        out.append((r, s, normals, np.radians(rng.uniform(0.5, 15.0, 24))))
    return out


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
def test_equals_the_cell_by_cell_sum_for_narrow_fields_close_to_the_ground():
    amap = AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_1x1.csv")
    cases = _narrow_low_cases(15, 20)
    assert all(cell_sum(amap, *c, R_EARTH_MEAN).max() > 0 for c in cases[:5])
    _assert_equals_cell_sum(amap, cases)


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
@pytest.mark.parametrize("file_name", ["Earth_ALB_2018_CERES_Clear_1x1.csv",
                                       "Earth_ALB_2018_CERES_All_5x5.csv"])
def test_against_basilisks_albedo_module(file_name):
    amap = AlbedoMap.from_file(ALBEDO_DATA / file_name)
    ours, theirs = [], []
    fov = math.radians(60)
    for r, s, normals in _geometries(5, 30):
        ref = basilisk_reference.BasiliskAlbedo(normals, fov, ALBEDO_DATA, file_name)
        theirs.append(ref.ratio(r, s))
        ours.append(albedo_ratio(amap, r, s, normals, fov))
    ours, theirs = np.concatenate(ours), np.concatenate(theirs)
    # both are zero together (facing away, night)
    assert np.all((ours == 0) == (theirs == 0)) or np.abs(ours - theirs)[(ours == 0) != (theirs == 0)].max() < 1e-3
    big = theirs > 1e-3
    rel = np.abs(ours[big] / theirs[big] - 1)
    assert big.sum() > 60
    assert np.median(rel) <= 0.005 and rel.max() <= 0.02, (np.median(rel), rel.max())


# --- the fast sum against its definition, cell by cell -----------------------------------------

def _cases(seed, count):
    """(r_sc, r_sun, normals (24, 3), fov (24,)) from 300 km to 400,000 km, the sun anywhere
    (day, terminator, night), normals towards nadir and anywhere, fields of view of 60 deg and
    from 1 to 180 deg (narrow ones and low altitudes take the integral's per-pair path)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        up, r, sun = _place(rng, 300e3, 4e8, 180)
        normals = rng.standard_normal((24, 3))
        normals[:8] = -up + 0.4 * rng.standard_normal((8, 3))
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        fov = np.where(rng.random(24) < 0.6, math.radians(60.0),
                       rng.uniform(math.radians(1.0), math.pi, 24))
        out.append((r, sun, normals, fov))
    return out


def _assert_equals_cell_sum(amap, cases, radius=R_EARTH_MEAN):
    for r, s, normals, fov in cases:
        ours = albedo_ratio(amap, r, s, normals, fov, radius)
        ref = cell_sum(amap, r, s, normals, fov, radius)
        assert np.all((ours == 0.0) == (ref == 0.0)), (r, s, ours, ref)
        rel = np.abs(ours - ref) / np.where(ref == 0.0, 1.0, np.abs(ref))
        assert rel.max() <= 1e-12, (amap.name, np.linalg.norm(r) - radius, rel.max(),
                                    fov[rel.argmax()], ours[rel.argmax()], ref[rel.argmax()])


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
@pytest.mark.parametrize("file_name", ["Earth_ALB_2018_CERES_Clear_1x1.csv",
                                       "Earth_ALB_2018_CERES_All_5x5.csv",
                                       "Earth_ALB_2018_CERES_Clear_10x10.csv",
                                       "earthReflectivityMean_1p25x1.dat"])
def test_equals_the_cell_by_cell_sum_to_1e_12(file_name):
    _assert_equals_cell_sum(AlbedoMap.from_file(ALBEDO_DATA / file_name), _cases(11, 25))


def test_equals_the_cell_by_cell_sum_on_uneven_grids_with_holes():
    rng = np.random.default_rng(4)
    # 2-degree columns, uneven latitude bands, cells without data and with albedo 0
    edges = np.sort(np.concatenate([[-90.0, 90.0], rng.uniform(-89.0, 89.0, 70)]))
    grid = rng.uniform(0.05, 0.6, (71, 180))
    grid[10:20, 30:60] = np.nan
    grid[40, :] = 0.0
    amap = AlbedoMap(grid, edges, lon0_deg=-37.0, name="uneven")
    _assert_equals_cell_sum(amap, _cases(12, 15))
    _assert_equals_cell_sum(AlbedoMap.lookup_table("all", 1), _cases(13, 10), radius=3.39e6)


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
def test_a_call_depends_on_its_inputs_only_not_on_the_calls_before():
    """The integrator keeps the blocks it looked at between calls; a call gives the same bits as
    the same call made first (an FMU state restored into a new instance replays bit for bit)."""
    amap = AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_1x1.csv")
    warm = AlbedoIntegrator(amap, R_EARTH_MEAN)
    rng = np.random.default_rng(6)
    normals = rng.standard_normal((24, 3))
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    cos_fov = np.cos(np.full(24, math.radians(60.0)))
    rate, found = 2.0 * math.pi / 5940.0, set()
    for k in range(0, 400, 2):
        t = float(k)
        r = (R_EARTH_MEAN + 730e3) * np.array([math.cos(rate * t), 0.8 * math.sin(rate * t),
                                                0.6 * math.sin(rate * t)])
        s = AU * np.array([math.cos(2e-3 * t), math.sin(2e-3 * t), 0.4])
        ours = warm.ratio(r, s, normals, cos_fov)
        found.add(warm._local.candidates[0])
        first = AlbedoIntegrator(amap, R_EARTH_MEAN).ratio(r, s, normals, cos_fov)
        assert np.array_equal(ours, first), (k, ours - first)
    assert len(found) >= 5        # the blocks were found again along the way


def test_threads_sharing_an_integrator_get_their_own_results():
    amap = AlbedoMap.constant(0.3)
    integrator = amap.integrator(R_EARTH_MEAN)
    cases = _cases(14, 12)
    alone = [integrator.ratio(r, s, n, np.cos(f)) for r, s, n, f in cases]
    with ThreadPoolExecutor(4) as pool:
        for _ in range(3):
            together = list(pool.map(lambda c: integrator.ratio(c[0], c[1], c[2], np.cos(c[3])),
                                     cases))
            assert all(np.array_equal(a, b) for a, b in zip(alone, together))


@pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
def test_equals_the_block_by_block_sum_along_an_orbit_through_the_terminator_and_eclipse():
    """Consecutive 1-s steps of the paper scenarios' orbit (2018-06-01, 730 km, the default 24
    photodiodes, a random attitude each step), through eclipse entry (t = 2280 s) and exit
    (4380 s) and over the sunlit north polar pass: one integrator called in order (its
    candidate blocks reused between steps) equals the uncached block-by-block sum of main before
    issue 24's fourth pass (tests/albedo_blocks_reference.py) to 1e-12, and is 0 exactly where
    that sum is."""
    from albedo_blocks_reference import blocks_ratio
    from fmus.common.attitude import mrp_to_dcm, random_mrp
    from fmus.common.earth import dcm_EN
    from fmus.css_albedo.constellation import Constellation
    from fmus.orbit_env.environment import OrbitEnvironmentCore

    amap = AlbedoMap.from_file(ALBEDO_DATA / "Earth_ALB_2018_CERES_Clear_1x1.csv")
    fast = AlbedoIntegrator(amap, R_EARTH_MEAN)
    c = Constellation.default()
    cos_fov = np.cos(c.fov)
    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    rng = np.random.default_rng(24)
    keys, zero, dusk, lit = set(), 0, 0, 0
    for t in [*range(2200, 2330), *range(4330, 4460), *range(1300, 1400)]:
        v = env.evaluate(float(t))
        dcm = dcm_EN(v["gmst"][0])
        r, s = dcm @ np.array(v["r_BN_N"]), dcm @ np.array(v["r_SN_N"])
        normals = c.normals_B @ (dcm @ mrp_to_dcm(random_mrp(rng)).T).T
        ours = fast.ratio(r, s, normals, cos_fov)
        ref = blocks_ratio(fast, r, s, normals, cos_fov)
        keys.add(fast._local.candidates[0])
        rel = np.abs(ours - ref) / np.where(ref == 0.0, 1.0, np.abs(ref))
        assert np.all((ours == 0.0) == (ref == 0.0)) and rel.max() <= 1e-12, (
            t, rel.max(), ours.tolist(), ref.tolist())
        zero += not ref.any()
        dusk += 0.0 < ref.max() <= 1e-3
        lit += ref.max() > 1e-3
    assert min(zero, dusk, lit) >= 50, (zero, dusk, lit)   # eclipse, the terminator and day
    assert len(keys) <= 40, len(keys)                      # the candidates were reused
