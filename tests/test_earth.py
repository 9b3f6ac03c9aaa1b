"""GMST against astropy's IAU-82 implementation (ERFA gmst82), with UT1 = UTC on both sides."""

import math
import warnings

import numpy as np
import pytest

from fmus.common.earth import dcm_EN, gmst
from fmus.common.utc import UtcEpoch

astropy_time = pytest.importorskip("astropy.time")


def test_gmst_matches_astropy_iau1982_to_a_tenth_of_a_milliarcsecond():
    rng = np.random.default_rng(7)
    worst = 0.0
    for jd_total in 2451545.0 + rng.uniform(-20 * 365.25, 20 * 365.25, 50):
        e = UtcEpoch.from_jd(jd_total)
        t = astropy_time.Time(e.jd, e.fr, format="jd", scale="ut1")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reference = t.sidereal_time("mean", "greenwich", model="IAU1982").radian
        diff = abs((gmst(e.jd, e.fr) - reference + math.pi) % (2 * math.pi) - math.pi)
        worst = max(worst, diff)
    assert worst < 5e-10, f"worst GMST difference {worst:.3e} rad"


def test_gmst_is_in_range_and_advances_at_the_sidereal_rate():
    e = UtcEpoch.parse("2018-06-01T00:00:00Z")
    g0 = gmst(*e.plus(0.0))
    g1 = gmst(*e.plus(600.0))
    assert 0.0 <= g0 < 2 * math.pi
    rate = ((g1 - g0) % (2 * math.pi)) / 600.0
    assert abs(rate - 7.2921158553e-5) < 1e-12, rate


def test_dcm_EN_is_a_rotation_about_z():
    c = dcm_EN(0.7)
    assert np.allclose(c @ c.T, np.eye(3), atol=1e-15)
    assert np.allclose(c @ [0, 0, 1.0], [0, 0, 1.0])
    # the Greenwich meridian (x_E) lies at angle gmst from x_N
    assert np.allclose(c @ [math.cos(0.7), math.sin(0.7), 0.0], [1.0, 0.0, 0.0])
