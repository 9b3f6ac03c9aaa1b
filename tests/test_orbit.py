"""SGP4 wrapper: Vallado's verification vectors, the sgp4 package's own result, TLE checks."""

import math
from importlib.resources import files

import numpy as np
import pytest
from sgp4.api import WGS72, Satrec

from fmus.common.errors import ConfigError
from fmus.common.utc import UtcEpoch
from fmus.orbit_env.orbit import Orbit, TleError, tle_checksum, tle_from_elements, validate_tle

ISS_1 = "1 25544U 98067A   18152.50000000  .00001635  00000-0  32255-4 0  9990"
ISS_2 = "2 25544  51.6401 106.5447 0003822 180.3325 283.5367 15.54008439116170"


def _fix_checksum(line):
    return line[:68] + str(tle_checksum(line))


ISS_1, ISS_2 = _fix_checksum(ISS_1), _fix_checksum(ISS_2)


def _vallado_cases():
    """(line1, line2, [(tsince_min, r_km, v_km_s), ...]) from SGP4-VER.TLE and tcppver.out,
    Vallado's verification set as shipped with the sgp4 package."""
    tles = {}
    lines = files("sgp4").joinpath("SGP4-VER.TLE").read_text().splitlines()
    for a, b in zip(lines, lines[1:]):
        if a.startswith("1 ") and b.startswith("2 "):
            tles[int(a[2:7])] = (a[:69], b[:69])
    cases, current = {}, None
    for row in files("sgp4").joinpath("tcppver.out").read_text().splitlines():
        parts = row.split()
        if len(parts) == 2 and parts[1] == "xx":
            current = int(parts[0])
            cases[current] = []
        elif current is not None and len(parts) >= 7:
            values = [float(p) for p in parts[:7]]
            cases[current].append((values[0], values[1:4], values[4:7]))
    return [(n, *tles[n], cases[n]) for n in (5, 4632, 6251, 8195, 9880, 28057) if n in tles]


@pytest.mark.parametrize("satnum, line1, line2, rows", _vallado_cases())
def test_against_vallado_verification_vectors(satnum, line1, line2, rows):
    sat = Satrec.twoline2rv(line1, line2, WGS72)
    orbit = Orbit(_fix_checksum(line1), _fix_checksum(line2),
                  UtcEpoch(sat.jdsatepoch, sat.jdsatepochF))
    worst_r = worst_v = 0.0
    for tsince, r_km, v_kms in rows:
        r, v = orbit.rv_N(tsince * 60.0)
        worst_r = max(worst_r, np.abs(np.array(r) - np.array(r_km) * 1e3).max())
        worst_v = max(worst_v, np.abs(np.array(v) - np.array(v_kms) * 1e3).max())
    # tcppver.out prints 8 decimals of km; 1 mm / 1 um/s leaves room for the jd/fr split only
    assert worst_r < 1e-3 and worst_v < 1e-6, (satnum, worst_r, worst_v)


def test_wrapper_equals_the_sgp4_package_with_a_run_epoch_after_the_tle_epoch():
    epoch = UtcEpoch.parse("2018-06-01T13:00:00Z")
    orbit = Orbit(ISS_1, ISS_2, epoch)
    sat = Satrec.twoline2rv(ISS_1, ISS_2, WGS72)
    for k in (0, 1, 17, 5000):
        t = 10.0 * k
        r, v = orbit.rv_N(t)
        # the sgp4 package on the same instant, given as its own two-part date
        err, r_ref, v_ref = sat.sgp4(2458270.5, 13 / 24 + t / 86400.0)
        assert err == 0
        assert np.abs(np.array(r) - np.array(r_ref) * 1e3).max() < 1e-4, (t, r, r_ref)
        assert np.abs(np.array(v) - np.array(v_ref) * 1e3).max() < 1e-7


def test_mean_elements_give_the_paper_orbit():
    line1, line2 = tle_from_elements("2018-06-01T00:00:00Z", alt_km=730.0, incl_deg=96.5)
    orbit = Orbit(line1, line2, UtcEpoch.parse("2018-06-01T00:00:00Z"))
    radii, normals = [], []
    for t in np.arange(0.0, 6000.0, 20.0):
        r, v = orbit.rv_N(t)
        radii.append(np.linalg.norm(r))
        normals.append(np.cross(r, v) / np.linalg.norm(np.cross(r, v)))
    mean_alt_km = (np.mean(radii) - 6378135.0) / 1e3
    incl = math.degrees(math.acos(np.mean(normals, axis=0)[2]))
    assert abs(mean_alt_km - 730.0) < 10.0, mean_alt_km
    assert abs(incl - 96.5) < 0.1, incl
    assert line1[18:32] == "18152.00000000"


@pytest.mark.parametrize("line1, line2, words", [
    (ISS_1[:-3], ISS_2, "tle_line1 has 66 characters"),
    (ISS_1, ISS_2[:68] + str((int(ISS_2[68]) + 1) % 10), "tle_line2 checksum"),
    (ISS_1[:20] + "x" + ISS_1[21:], ISS_2, r"tle_line1 columns 21-32 \(epoch day\) are not a number"),
    (ISS_1, ISS_2[:8] + " 5x.6401" + ISS_2[16:], r"tle_line2 columns 9-16 \(inclination\)"),
    ("2" + ISS_1[1:], ISS_2, "must start with '1 '"),
    (ISS_1, ISS_2[:2] + "25545" + ISS_2[7:], "different satellites"),
])
def test_malformed_tles_are_refused_with_the_line_and_column(line1, line2, words):
    # re-checksum all but the checksum case so that only the intended defect remains
    if "checksum" not in words and len(line1) == 69 and len(line2) == 69:
        line1, line2 = _fix_checksum(line1), _fix_checksum(line2)
    with pytest.raises(TleError, match=words):
        validate_tle(line1, line2)


def test_tle_error_is_a_value_error_for_callers():
    assert issubclass(TleError, ConfigError) and issubclass(TleError, ValueError)


def test_bad_mean_elements():
    with pytest.raises(ConfigError, match="perigee inside the Earth"):
        tle_from_elements("2018-06-01T00:00:00Z", alt_km=100.0, ecc=0.5)
    with pytest.raises(ConfigError, match="ecc"):
        tle_from_elements("2018-06-01T00:00:00Z", ecc=1.2)
