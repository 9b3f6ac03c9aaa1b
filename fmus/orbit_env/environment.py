"""The OrbitEnvironment core: SGP4 orbit, sun, shadow, IGRF field and GMST at one instant.

Frames: N = TEME, E = Earth-fixed (from N by GMST). Units: SI (m, m/s, T, rad).
"""

import math

from ..common.earth import gmst as gmst_angle
from ..common.errors import ConfigError
from ..common.state import Stateful
from ..common.utc import UtcEpoch
from .igrf import Igrf
from .orbit import Orbit, check_tle_age, tle_from_elements, validate_tle
from .shadow import shadow_fraction
from .sun import sun_position_N

#: the paper's orbit (Sec. V.B): near circular, 730 km mean altitude, 96.5 deg inclination
PAPER_ELEMENTS = dict(alt_km=730.0, incl_deg=96.5, ecc=0.001, raan_deg=60.0, argp_deg=0.0,
                      mean_anomaly_deg=0.0, bstar=0.0)

OUTPUTS = {
    # name: (size, unit, description)
    "r_BN_N": (3, "m", "spacecraft position in N (TEME)"),
    "v_BN_N": (3, "m/s", "spacecraft velocity in N (TEME)"),
    "r_SN_N": (3, "m", "sun position from the Earth's centre in N"),
    "sHat_N": (3, "1", "unit vector from the spacecraft to the sun in N"),
    "sun_distance": (1, "m", "distance from the spacecraft to the sun"),
    "shadow": (1, "1", "visible fraction of the solar disc (0 umbra .. 1 sunlit), conical model"),
    "B_N": (3, "T", "IGRF-14 magnetic field at the spacecraft in N"),
    "gmst": (1, "rad", "Greenwich mean sidereal time (IAU-82), angle from N to E about z"),
}


class OrbitEnvironmentCore(Stateful):
    """Environment at the spacecraft.

    ``OrbitEnvironmentCore(epoch_utc, tle_line1="", tle_line2="", stop_time=None,
    tle_max_age_days=30.0, **elements)``: the run epoch (ISO 8601 UTC); a TLE, refused when the run
    (from the epoch to ``stop_time`` [s]) reaches further than ``tle_max_age_days`` [day] from the
    TLE's epoch, or, when both lines are empty, SGP4 mean elements at the run epoch (keywords of
    :func:`tle_from_elements`; the paper's orbit by default).
    """

    STATE = ("values",)

    def __init__(self, epoch_utc, tle_line1="", tle_line2="", stop_time=None,
                 tle_max_age_days=30.0, **elements):
        self.epoch = UtcEpoch.parse(epoch_utc, "epoch_utc")
        if bool(tle_line1.strip()) != bool(tle_line2.strip()):
            raise ConfigError("give both tle_line1 and tle_line2, or neither (then the mean "
                              "elements alt_km, incl_deg, ... are used)")
        if not tle_line1.strip():
            params = dict(PAPER_ELEMENTS)
            unknown = set(elements) - set(params)
            if unknown:
                raise ConfigError(f"unknown orbit element(s) {sorted(unknown)}; "
                                  f"known: {sorted(params)}")
            params.update(elements)
            tle_line1, tle_line2 = tle_from_elements(epoch_utc, **params)
        else:
            validate_tle(tle_line1, tle_line2)
            check_tle_age(tle_line1, self.epoch, stop_time or 0.0, tle_max_age_days)
        self.orbit = Orbit(tle_line1, tle_line2, self.epoch)
        self.igrf = Igrf()
        self.igrf.check_epoch(self.epoch.jd, self.epoch.fr, "epoch_utc")
        if stop_time is not None:
            jd, fr = self.epoch.plus(stop_time)
            self.igrf.check_epoch(jd, fr, f"epoch_utc + stop time ({stop_time} s)")
        self.values = {name: [0.0] * size for name, (size, _, _) in OUTPUTS.items()}

    def evaluate(self, t):
        """Compute every output at ``t`` [s] after the epoch; returns ``self.values`` (name -> list)."""
        r, v = self.orbit.rv_N(t)
        jd, fr = self.epoch.plus(t)
        r_sun = sun_position_N(((jd - 2451545.0) + fr) / 36525.0)
        d = (r_sun[0] - r[0], r_sun[1] - r[1], r_sun[2] - r[2])
        dn = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        theta = gmst_angle(jd, fr)
        c, s = math.cos(theta), math.sin(theta)
        r_E = (c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2])
        b_E = self.igrf.field_E_tuple(r_E, jd, fr)
        out = self.values
        out["r_BN_N"] = list(r)
        out["v_BN_N"] = list(v)
        out["r_SN_N"] = list(r_sun)
        out["sHat_N"] = [d[0] / dn, d[1] / dn, d[2] / dn]
        out["sun_distance"] = [dn]
        out["shadow"] = [shadow_fraction(r, r_sun)]
        out["B_N"] = [c * b_E[0] - s * b_E[1], s * b_E[0] + c * b_E[1], b_E[2]]
        out["gmst"] = [theta]
        return out
