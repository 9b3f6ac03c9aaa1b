"""UTC epochs as ISO 8601 text and as two-part Julian dates.

A two-part Julian date ``(jd, fr)`` keeps the whole-day part and the fraction apart so that
microseconds survive in double precision, the convention of the sgp4 package.

UTC is treated as a continuous scale inside a run (leap seconds are not inserted) and UT1 is taken
equal to UTC (|UT1 - UTC| < 0.9 s, i.e. < 4 mdeg of Earth rotation). Both are stated in the report.
"""

import math
import re

from .constants import DAY, JD_J2000, JULIAN_CENTURY
from .errors import ConfigError

_ISO = re.compile(
    r"^(?P<y>\d{4})-(?P<mo>\d{2})-(?P<d>\d{2})"
    r"(?:[T ](?P<h>\d{2}):(?P<mi>\d{2})(?::(?P<s>\d{2})(?P<frac>\.\d+)?)?)?"
    r"(?P<tz>Z|[+-]00:?00|UTC)?$"
)


def julian_day_number(year, month, day):
    """Julian day number (integer) of a proleptic Gregorian calendar date (Fliegel & Van Flandern 1968)."""
    a = (14 - month) // 12
    y = year + 4800 - a
    m = month + 12 * a - 3
    return day + (153 * m + 2) // 5 + 365 * y + y // 4 - y // 100 + y // 400 - 32045


class UtcEpoch:
    """A UTC instant, held as a two-part Julian date.

    Build it with :meth:`parse` (ISO 8601 text) or :meth:`from_jd`; read it with :attr:`jd`,
    :attr:`fr`, :meth:`plus` and :meth:`decimal_year`.
    """

    __slots__ = ("jd", "fr", "text")

    def __init__(self, jd, fr, text=None):
        #: [day] whole part of the Julian date, always ending in .5 (midnight)
        self.jd = float(jd)
        #: [day] fraction of the day since midnight, 0 <= fr < 1
        self.fr = float(fr)
        self.text = text

    @classmethod
    def parse(cls, text, name="epoch_utc"):
        """Parse ``YYYY-MM-DD[THH:MM[:SS[.fff]]][Z]`` (UTC). ``name`` is used in error messages."""
        if not isinstance(text, str):
            raise ConfigError(f"{name} must be an ISO 8601 UTC string such as "
                              f"'2018-06-01T00:00:00Z', got {text!r}")
        m = _ISO.match(text.strip())
        if m is None:
            raise ConfigError(f"{name}={text!r} is not an ISO 8601 UTC time; write it as "
                              "'2018-06-01T00:00:00Z' (a time zone other than UTC is not accepted)")
        year, month, day = int(m["y"]), int(m["mo"]), int(m["d"])
        hour = int(m["h"] or 0)
        minute = int(m["mi"] or 0)
        second = int(m["s"] or 0)
        frac = float(m["frac"]) if m["frac"] else 0.0
        days_in_month = [31, 29 if (year % 4 == 0 and (year % 100 != 0 or year % 400 == 0)) else 28,
                         31, 30, 31, 30, 31, 31, 30, 31, 30, 31]
        if not 1 <= month <= 12 or not 1 <= day <= days_in_month[month - 1]:
            raise ConfigError(f"{name}={text!r}: no such calendar date")
        if hour > 23 or minute > 59 or second > 59:
            raise ConfigError(f"{name}={text!r}: hour must be 0-23, minute and second 0-59 "
                              "(leap seconds are not supported)")
        jd = julian_day_number(year, month, day) - 0.5
        fr = (hour * 3600 + minute * 60 + second + frac) / DAY
        return cls(jd, fr, text.strip())

    @classmethod
    def from_jd(cls, jd, fr=0.0):
        """Build from a two-part Julian date (any split); normalises so that jd ends in .5."""
        whole = math.floor(jd - 0.5) + 0.5
        fr = fr + (jd - whole)
        shift = math.floor(fr)
        return cls(whole + shift, fr - shift)

    def plus(self, seconds):
        """Two-part Julian date ``(jd, fr)`` of this epoch plus ``seconds`` [s]."""
        fr = self.fr + seconds / DAY
        shift = math.floor(fr)
        return self.jd + shift, fr - shift

    def centuries_j2000(self, seconds=0.0):
        """[century] Julian centuries since J2000.0 at this epoch plus ``seconds`` [s]."""
        jd, fr = self.plus(seconds)
        return ((jd - JD_J2000) + fr) / JULIAN_CENTURY

    def decimal_year(self, seconds=0.0):
        """[year] calendar year with fraction, days counted in the year's own length."""
        jd, fr = self.plus(seconds)
        year = self.calendar(seconds)[0]
        start = julian_day_number(year, 1, 1) - 0.5
        length = julian_day_number(year + 1, 1, 1) - 0.5 - start
        return year + ((jd - start) + fr) / length

    def calendar(self, seconds=0.0):
        """(year, month, day, hour, minute, second) of this epoch plus ``seconds``; second is a float."""
        jd, fr = self.plus(seconds)
        jdn = int(jd + 0.5)
        a = jdn + 32044
        b = (4 * a + 3) // 146097
        c = a - 146097 * b // 4
        d = (4 * c + 3) // 1461
        e = c - 1461 * d // 4
        m = (5 * e + 2) // 153
        day = e - (153 * m + 2) // 5 + 1
        month = m + 3 - 12 * (m // 10)
        year = 100 * b + d - 4800 + m // 10
        secs = fr * DAY
        hour = int(secs // 3600)
        minute = int((secs - 3600 * hour) // 60)
        return year, month, day, hour, minute, secs - 3600 * hour - 60 * minute

    def isoformat(self, seconds=0.0):
        """ISO 8601 text (UTC, millisecond resolution) of this epoch plus ``seconds``."""
        y, mo, d, h, mi, s = self.calendar(seconds)
        return f"{y:04d}-{mo:02d}-{d:02d}T{h:02d}:{mi:02d}:{s:06.3f}Z"

    def unix_ns(self, seconds=0.0):
        """[ns] integer nanoseconds since 1970-01-01T00:00:00 UTC (leap seconds not counted)."""
        jd, fr = self.plus(0.0)
        days = round(jd - 2440587.5)
        return days * 86_400_000_000_000 + round(fr * DAY * 1e9) + round(seconds * 1e9)

    def __repr__(self):
        return f"UtcEpoch({self.isoformat()!r})"
