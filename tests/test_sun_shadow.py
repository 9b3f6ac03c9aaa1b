"""The sun against astropy in TEME; the conical shadow's physical properties."""

import math
import warnings

import numpy as np
import pytest

from fmus.common.constants import AU, R_EARTH_EQUATORIAL, R_SUN
from fmus.common.utc import UtcEpoch
from fmus.orbit_env.shadow import shadow_fraction
from fmus.orbit_env.sun import sun_position_N


def test_sun_direction_within_a_hundredth_of_a_degree_of_astropy_in_teme():
    coords = pytest.importorskip("astropy.coordinates")
    from astropy.time import Time
    from astropy.utils import iers

    iers.conf.auto_download = False
    rng = np.random.default_rng(3)
    worst = 0.0
    for jd in 2451545.0 + rng.uniform(-10 * 365.25, 25 * 365.25, 40):
        t = Time(jd, format="jd", scale="utc")
        t.delta_ut1_utc = 0.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ref = coords.get_sun(t).transform_to(coords.TEME(obstime=t)).cartesian.xyz.to_value("m")
        ours = np.array(sun_position_N(UtcEpoch.from_jd(jd).centuries_j2000()))
        cosang = ours @ ref / (np.linalg.norm(ours) * np.linalg.norm(ref))
        worst = max(worst, math.degrees(math.acos(min(1.0, cosang))))
        assert abs(np.linalg.norm(ours) / np.linalg.norm(ref) - 1) < 2e-4
    assert worst < 0.01, f"worst sun direction error {worst:.5f} deg"


def test_sun_distance_within_the_orbit_bounds():
    for t in np.linspace(-1, 1, 25):
        d = np.linalg.norm(sun_position_N(t)) / AU
        assert 0.983 < d < 1.017, d


R = 7_000_000.0
SUN = np.array([AU, 0.0, 0.0])


def test_sunlit_side_and_umbra():
    assert shadow_fraction([R, 0, 0], SUN) == 1.0
    assert shadow_fraction([0, R, 0], SUN) == 1.0
    assert shadow_fraction([-R, 0, 0], SUN) == 0.0
    assert shadow_fraction([-R, 100e3, 0], SUN) == 0.0


def test_penumbra_is_monotonic_and_has_the_expected_width():
    # walk out of the shadow across its edge, behind the Earth at distance R
    ys = np.linspace(R_EARTH_EQUATORIAL - 200e3, R_EARTH_EQUATORIAL + 200e3, 401)
    f = np.array([shadow_fraction([-math.sqrt(R * R - y * y), y, 0.0], SUN) for y in ys])
    assert np.all(np.diff(f) >= -1e-12), "shadow fraction must grow out of the shadow"
    assert f[0] == 0.0 and f[-1] == 1.0
    partial = ys[(f > 0.0) & (f < 1.0)]
    # penumbra width ~ 2 * x * tan(sun's angular radius), x the distance behind the terminator
    x = math.sqrt(R * R - R_EARTH_EQUATORIAL ** 2)
    expected = 2 * x * R_SUN / AU
    width = partial.max() - partial.min()
    assert abs(width - expected) < 0.15 * expected, (width, expected)


def test_half_covered_sun_gives_about_half_light():
    # on the shadow cylinder's edge, far enough that the cone is close to the cylinder
    y = R_EARTH_EQUATORIAL
    x = -1000e3
    f = shadow_fraction([x, y, 0.0], SUN)
    assert 0.3 < f < 0.7, f


def test_inside_the_planet_is_dark():
    assert shadow_fraction([1e6, 0, 0], SUN) == 0.0
