import math

import pytest

from fmus.common.errors import ConfigError
from fmus.common.utc import UtcEpoch


def test_j2000_noon_is_2451545():
    e = UtcEpoch.parse("2000-01-01T12:00:00Z")
    assert e.jd + e.fr == 2451545.0
    assert e.jd == 2451544.5 and e.fr == 0.5


@pytest.mark.parametrize("text, jd", [
    ("1957-10-04T19:28:34Z", 2436116.31150463),      # Sputnik 1 launch (Vallado Example 3-4 style)
    ("2018-06-01T00:00:00Z", 2458270.5),
    ("1900-01-01", 2415020.5),
])
def test_known_julian_dates(text, jd):
    e = UtcEpoch.parse(text)
    assert abs((e.jd + e.fr) - jd) < 1e-8, (e.jd, e.fr, jd)


def test_plus_keeps_fraction_in_range_and_is_exact_for_whole_days():
    e = UtcEpoch.parse("2018-06-01T23:59:59.5Z")
    jd, fr = e.plus(1.0)
    assert jd == 2458271.5 and abs(fr * 86400 - 0.5) < 1e-6
    jd, fr = e.plus(-86400.0 * 3)
    assert jd == 2458267.5


def test_calendar_round_trip_and_iso():
    e = UtcEpoch.parse("2018-03-01T00:00:00Z")
    assert e.isoformat(3600 * 25 + 1.25) == "2018-03-02T01:00:01.250Z"
    assert e.calendar(-1.0)[:3] == (2018, 2, 28)


def test_unix_ns_matches_posix_time():
    e = UtcEpoch.parse("2018-06-01T00:00:00Z")
    assert e.unix_ns() == 1527811200 * 10**9
    assert e.unix_ns(1.5) == 1527811201_500_000_000


def test_decimal_year():
    assert UtcEpoch.parse("2018-01-01").decimal_year() == 2018.0
    assert math.isclose(UtcEpoch.parse("2020-07-02T00:00:00Z").decimal_year(), 2020 + 183 / 366)


@pytest.mark.parametrize("bad, words", [
    ("2018-13-01T00:00:00Z", "no such calendar date"),
    ("2018-02-29T00:00:00Z", "no such calendar date"),
    ("2018-06-01T24:00:00Z", "hour must be"),
    ("2018-06-01T00:00:60Z", "leap seconds"),
    ("June 1 2018", "not an ISO 8601"),
    ("2018-06-01T00:00:00+02:00", "not an ISO 8601"),
    (20180601, "must be an ISO 8601"),
])
def test_bad_epochs_name_the_input(bad, words):
    with pytest.raises(ConfigError, match=words) as info:
        UtcEpoch.parse(bad, "epoch_utc")
    assert "epoch_utc" in str(info.value)
