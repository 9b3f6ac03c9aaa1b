"""SGP4 orbits from a two-line element set or from mean elements (the paper's 730 km, 96.5 deg orbit).

Positions and velocities are in N = TEME, in metres and metres per second.
"""

import math

from sgp4.api import SGP4_ERRORS, WGS72, Satrec
from sgp4.earth_gravity import wgs72
from sgp4.exporter import export_tle

from ..common.errors import ConfigError, StepError
from ..common.utc import UtcEpoch


class TleError(ConfigError):
    """A two-line element set is malformed; the message names the line and column."""


# (first column, last column, name) of the numeric fields, 1-based inclusive, per line
_FIELDS = {
    1: [(3, 7, "satellite number"), (19, 20, "epoch year"), (21, 32, "epoch day"),
        (34, 43, "first derivative of mean motion"), (45, 52, "second derivative of mean motion"),
        (54, 61, "B* drag term"), (63, 63, "ephemeris type"), (65, 68, "element set number")],
    2: [(3, 7, "satellite number"), (9, 16, "inclination"), (18, 25, "right ascension"),
        (27, 33, "eccentricity"), (35, 42, "argument of perigee"), (44, 51, "mean anomaly"),
        (53, 63, "mean motion"), (64, 68, "revolution number")],
}


def tle_checksum(line):
    """The modulo-10 checksum of the first 68 columns of a TLE line (digits, and 1 per minus sign)."""
    return sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68]) % 10


def _parse_number(text):
    text = text.strip()
    if not text:
        return 0.0
    # implied-decimal exponent form, e.g. " 12345-3" = 0.12345e-3
    if len(text) >= 2 and text[-2] in "+-" and "." not in text:
        mantissa, exponent = text[:-2], text[-2:]
        sign = -1.0 if mantissa.startswith("-") else 1.0
        digits = mantissa.lstrip("+-")
        if not digits.isdigit():
            raise ValueError(text)
        return sign * float("0." + digits) * 10 ** int(exponent)
    return float(text)


def validate_tle(line1, line2):
    """Check a TLE: line numbers, 69 columns, numeric fields and checksums.

    Raises :class:`TleError` naming ``tle_line1``/``tle_line2``, the column range and what is wrong.
    Returns ``(line1, line2)`` with trailing white space removed.
    """
    lines = {}
    for number, line in ((1, line1), (2, line2)):
        name = f"tle_line{number}"
        if not isinstance(line, str):
            raise TleError(f"{name} must be a string, got {type(line).__name__}")
        line = line.rstrip()
        if len(line) != 69:
            raise TleError(f"{name} has {len(line)} characters; a TLE line has exactly 69 "
                           f"(got {line!r})")
        if line[0] != str(number) or line[1] != " ":
            raise TleError(f"{name} must start with '{number} ', got {line[:2]!r}")
        for first, last, what in _FIELDS[number]:
            field = line[first - 1:last]
            if field.strip() == "":
                if what in ("satellite number", "epoch year", "epoch day", "mean motion",
                            "inclination", "eccentricity"):
                    raise TleError(f"{name} columns {first}-{last} ({what}) are empty")
                continue
            try:
                if number == 2 and what == "eccentricity":
                    if not field.strip().isdigit():
                        raise ValueError(field)
                elif what == "satellite number":
                    if not (field.strip().isdigit() or field.strip()[:1].isalpha()):
                        raise ValueError(field)
                else:
                    _parse_number(field)
            except (ValueError, IndexError):
                raise TleError(f"{name} columns {first}-{last} ({what}) are not a number: "
                               f"{field!r}") from None
        if not line[68].isdigit():
            raise TleError(f"{name} column 69 (checksum) must be a digit, got {line[68]!r}")
        expected = tle_checksum(line)
        if int(line[68]) != expected:
            raise TleError(f"{name} checksum is {line[68]} but the line sums to {expected}: "
                           "the line was mistyped or truncated")
        lines[number] = line
    if lines[1][2:7] != lines[2][2:7]:
        raise TleError(f"tle_line1 and tle_line2 name different satellites "
                       f"({lines[1][2:7]!r} vs {lines[2][2:7]!r})")
    return lines[1], lines[2]


def tle_from_elements(epoch_utc, alt_km=730.0, incl_deg=96.5, ecc=0.001, raan_deg=0.0,
                      argp_deg=0.0, mean_anomaly_deg=0.0, bstar=0.0, satnum=99999):
    """Two TLE lines for SGP4 mean elements at ``epoch_utc`` (ISO 8601 text).

    ``alt_km`` [km] sets the mean semi-major axis a = R_eq(WGS-72) + alt_km, from which the
    Kozai mean motion n = sqrt(mu/a^3) follows (WGS-72 constants, as SGP4 uses). Angles in degrees.
    The paper's orbit (near circular, 730 km mean altitude, 96.5 deg) is the default.
    """
    epoch = UtcEpoch.parse(epoch_utc, "epoch_utc")
    if not (0.0 <= ecc < 1.0):
        raise ConfigError(f"ecc={ecc} must be in [0, 1)")
    if not (0.0 <= incl_deg <= 180.0):
        raise ConfigError(f"incl_deg={incl_deg} must be in [0, 180]")
    a_km = wgs72.radiusearthkm + alt_km
    if a_km * (1.0 - ecc) <= wgs72.radiusearthkm:
        raise ConfigError(f"alt_km={alt_km} with ecc={ecc} puts perigee inside the Earth")
    n_rad_min = math.sqrt(wgs72.mu / a_km ** 3) * 60.0
    sat = Satrec()
    # sgp4init's epoch is days since 1949-12-31 00:00 UT
    days_1950 = (epoch.jd - 2433281.5) + epoch.fr
    sat.sgp4init(WGS72, "i", satnum, days_1950, bstar, 0.0, 0.0, ecc, math.radians(argp_deg),
                 math.radians(incl_deg), math.radians(mean_anomaly_deg), n_rad_min,
                 math.radians(raan_deg))
    line1, line2 = export_tle(sat)
    return validate_tle(line1, line2)


def tle_epoch(line1):
    """The epoch of a TLE (columns 19-32 of line 1: two-digit year, 57-99 meaning 19xx, and day of
    the year with its fraction, day 1.0 = 1 January 00:00 UTC) as a :class:`UtcEpoch`."""
    year = int(line1[18:20])
    year += 1900 if year >= 57 else 2000
    day = float(line1[20:32])
    start = UtcEpoch.parse(f"{year:04d}-01-01T00:00:00Z")
    jd, fr = start.plus((day - 1.0) * 86400.0)
    return UtcEpoch.from_jd(jd, fr)


def tle_age_days(line1, epoch, span_s=0.0):
    """[day] the largest |t - TLE epoch| over a run from ``epoch`` (UtcEpoch or ISO text) lasting
    ``span_s`` [s]."""
    if isinstance(epoch, str):
        epoch = UtcEpoch.parse(epoch, "epoch_utc")
    tle = tle_epoch(line1)
    start = (epoch.jd - tle.jd) + (epoch.fr - tle.fr)
    return max(abs(start), abs(start + span_s / 86400.0))


def check_tle_age(line1, epoch, span_s=0.0, max_days=30.0):
    """Raise :class:`ConfigError` if a run from ``epoch`` over ``span_s`` [s] reaches further than
    ``max_days`` [day] from the epoch of the TLE whose first line is ``line1``: SGP4's error grows
    with the time from the TLE's epoch (roughly 1-3 km per day for a low orbit)."""
    age = tle_age_days(line1, epoch, span_s)
    if age > max_days:
        raise ConfigError(f"the TLE's epoch {tle_epoch(line1).isoformat()} is {age:.1f} days from "
                          f"the run (epoch {epoch if isinstance(epoch, str) else epoch.text}, "
                          f"{span_s:g} s); SGP4 from a TLE is accepted up to tle_max_age_days = "
                          f"{max_days:g} days: use a TLE from the run's time, or raise "
                          "tle_max_age_days")
    return age


class Orbit:
    """An SGP4 satellite propagated from a UTC run epoch.

    ``Orbit(line1, line2, epoch)``: TLE lines (validated) and the run epoch (:class:`UtcEpoch`).
    """

    def __init__(self, line1, line2, epoch):
        self.line1, self.line2 = validate_tle(line1, line2)
        self.satrec = Satrec.twoline2rv(self.line1, self.line2, WGS72)
        self.epoch = epoch

    def rv_N(self, t):
        """Position [m] and velocity [m/s] in TEME, each a tuple of 3 floats, ``t`` [s] after the epoch.

        Raises :class:`StepError` with SGP4's own message when propagation fails (decay, e >= 1).
        """
        jd, fr = self.epoch.plus(t)
        err, r, v = self.satrec.sgp4(jd, fr)
        if err:
            raise StepError(f"SGP4 failed at t={t} s after {self.epoch.text}: {SGP4_ERRORS[err]}")
        return (r[0] * 1e3, r[1] * 1e3, r[2] * 1e3), (v[0] * 1e3, v[1] * 1e3, v[2] * 1e3)
