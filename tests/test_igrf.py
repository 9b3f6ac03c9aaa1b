"""IGRF-14 synthesis against ppigrf (an independent implementation of the same model)."""

import datetime as dt
import math

import numpy as np
import pytest

from fmus.common.earth import dcm_EN
from fmus.common.errors import ConfigError
from fmus.common.utc import UtcEpoch
from fmus.orbit_env.environment import OrbitEnvironmentCore
from fmus.orbit_env.igrf import Igrf, IgrfRangeError

ppigrf = pytest.importorskip("ppigrf")


@pytest.fixture(scope="module")
def igrf():
    return Igrf()


def _point(r, colat_deg, lon_deg):
    th, ph = math.radians(colat_deg), math.radians(lon_deg)
    return r * np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])


def test_field_within_one_nanotesla_of_ppigrf(igrf):
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(40):
        r = 6371.2e3 + rng.uniform(200e3, 3000e3)
        colat, lon = rng.uniform(0.5, 179.5), rng.uniform(-180, 180)
        when = dt.datetime(int(rng.integers(1900, 2030)), int(rng.integers(1, 13)), 1,
                           int(rng.integers(0, 24)))
        e = UtcEpoch.parse(when.strftime("%Y-%m-%dT%H:%M:%SZ"))
        ours = np.array(igrf.spherical_components(_point(r, colat, lon), e.jd, e.fr))
        ref = np.array([c.item() for c in ppigrf.igrf_gc(r / 1e3, colat, lon, when)])
        worst = max(worst, np.abs(ours - ref).max())
    assert worst < 1.0, f"worst difference {worst:.3e} nT"


def test_field_at_the_poles_is_finite(igrf):
    e = UtcEpoch.parse("2018-06-01")
    for z in (7e6, -7e6):
        b = igrf.field_E([0.0, 0.0, z], e.jd, e.fr)
        assert np.all(np.isfinite(b)) and 40e-6 < np.linalg.norm(b) < 60e-6


def test_dipole_falls_off_as_inverse_cube(igrf):
    e = UtcEpoch.parse("2018-06-01")
    def ratio(r):
        b1 = np.linalg.norm(igrf.field_E(_point(r, 60, 10), e.jd, e.fr))
        b2 = np.linalg.norm(igrf.field_E(_point(2 * r, 60, 10), e.jd, e.fr))
        return b1 / b2
    # far away only the dipole is left; the quadrupole's share shrinks as 1/r
    near, far = abs(ratio(40e6) - 8.0), abs(ratio(400e6) - 8.0)
    assert far < 0.012 and far < near / 5, (near, far)


def test_environment_field_in_teme_is_the_earth_fixed_field_rotated_by_gmst():
    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    out = env.evaluate(1234.0)
    r_N, b_N = np.array(out["r_BN_N"]), np.array(out["B_N"])
    c = dcm_EN(out["gmst"][0])
    r_E = c @ r_N
    r = np.linalg.norm(r_E)
    colat = math.degrees(math.acos(r_E[2] / r))
    lon = math.degrees(math.atan2(r_E[1], r_E[0]))
    when = dt.datetime(2018, 6, 1, 0, 20, 34)
    b_r, b_t, b_p = (v.item() for v in ppigrf.igrf_gc(r / 1e3, colat, lon, when))
    th, ph = math.radians(colat), math.radians(lon)
    e_r = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
    e_t = np.array([math.cos(th) * math.cos(ph), math.cos(th) * math.sin(ph), -math.sin(th)])
    e_p = np.array([-math.sin(ph), math.cos(ph), 0.0])
    expected_N = c.T @ (b_r * e_r + b_t * e_t + b_p * e_p) * 1e-9
    assert np.abs(b_N - expected_N).max() < 1e-9, (b_N, expected_N)


@pytest.mark.parametrize("epoch", ["1899-12-31T00:00:00Z", "2030-01-02T00:00:00Z"])
def test_epoch_outside_igrf14_is_refused(epoch):
    with pytest.raises(IgrfRangeError, match="outside IGRF-14's validity, 1900.0 to 2030.0"):
        OrbitEnvironmentCore(epoch)
    assert issubclass(IgrfRangeError, ConfigError)


def test_run_ending_after_2030_is_refused_at_setup():
    with pytest.raises(IgrfRangeError, match="stop time"):
        OrbitEnvironmentCore("2029-12-31T00:00:00Z", stop_time=3 * 86400.0)
