"""The albedo integral: an exact quadrature, physical properties, Basilisk as an independent check."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from conftest import ALBEDO_DATA
from fmus.common.constants import AU, R_EARTH_MEAN
from fmus.css_albedo import AlbedoMap, GeometryError, albedo_ratio

import basilisk_reference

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


def _geometries(seed, count):
    """(r_sc, r_sun, normals) over altitudes 500-20,000 km, sun angles 0-130 deg from the zenith
    (day, terminator and night), instruments from nadir through oblique to beyond the limb."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        alt = float(np.exp(rng.uniform(math.log(500e3), math.log(20000e3))))
        up = rng.standard_normal(3)
        up /= np.linalg.norm(up)
        side = np.cross(up, rng.standard_normal(3))
        side /= np.linalg.norm(side)
        sun_angle = math.radians(rng.uniform(0, 130))
        sun = AU * (math.cos(sun_angle) * up + math.sin(sun_angle) * side)
        normals = []
        for tilt in (0.0, 30.0, 60.0, 80.0, 100.0):
            p = np.cross(up, rng.standard_normal(3))
            p /= np.linalg.norm(p)
            normals.append(-math.cos(math.radians(tilt)) * up + math.sin(math.radians(tilt)) * p)
        out.append(((R_EARTH_MEAN + alt) * up, sun, np.array(normals)))
    return out


@pytest.mark.skipif(not basilisk_reference.available(), reason="Basilisk (bsk) is not installed")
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
