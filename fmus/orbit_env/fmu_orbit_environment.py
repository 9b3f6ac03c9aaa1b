"""OrbitEnvironment FMU: SGP4 orbit, sun, conical shadow and IGRF-14 field at the spacecraft.

The slave only maps variables; the physics is in :mod:`fmus.orbit_env.environment`.
"""

from fmus.orbit_env.environment import OUTPUTS, PAPER_ELEMENTS, OrbitEnvironmentCore
from fmus.slavekit import CoreSlave

_ELEMENT_UNITS = dict(alt_km=("km", "mean altitude above the WGS-72 equatorial radius"),
                      incl_deg=("deg", "inclination"), ecc=("1", "eccentricity"),
                      raan_deg=("deg", "right ascension of the ascending node"),
                      argp_deg=("deg", "argument of perigee"),
                      mean_anomaly_deg=("deg", "mean anomaly"),
                      bstar=("1/earth_radii", "SGP4 drag term B*"))
#: declared ranges (min, max); the core checks them again (perigee above the surface, e < 1)
_ELEMENT_RANGES = dict(incl_deg=(0.0, 180.0), ecc=(0.0, 1.0))


class OrbitEnvironment(CoreSlave):
    """Orbit and environment of one spacecraft (N = TEME, SI units)."""

    description = ("SGP4 orbit (TLE or mean elements), Vallado sun, conical Earth shadow and "
                   "IGRF-14 magnetic field, all in TEME")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_param("epoch_utc", "2018-06-01T00:00:00Z",
                       description="UTC epoch of t = 0, ISO 8601 (e.g. 2018-06-01T00:00:00Z)")
        self.add_param("tle_line1", "", description="TLE line 1 (69 characters); empty: use the "
                       "mean elements below at epoch_utc")
        self.add_param("tle_line2", "", description="TLE line 2 (69 characters)")
        self.add_param("tle_max_age_days", 30.0, "d", "largest time between the TLE's epoch and "
                       "any moment of the run (SGP4's error grows by about 1-3 km a day)",
                       minimum=0.0)
        for name, default in PAPER_ELEMENTS.items():
            unit, text = _ELEMENT_UNITS[name]
            low, high = _ELEMENT_RANGES.get(name, (None, None))
            self.add_param(name, float(default), unit, f"SGP4 mean element: {text} "
                           "(used when the TLE lines are empty)", minimum=low, maximum=high)
        for name, (size, unit, text) in OUTPUTS.items():
            self.add_output(name, size, unit, text)

    def make_core(self):
        p = self.params
        elements = {name: p[name] for name in PAPER_ELEMENTS}
        stop = None if self.stop_time is None else self.stop_time - self.start_time
        return OrbitEnvironmentCore(p["epoch_utc"], p["tle_line1"], p["tle_line2"],
                                    stop_time=stop, tle_max_age_days=p["tle_max_age_days"],
                                    **elements)

    def initial_outputs(self):
        self.publish(self.core.evaluate(0.0))

    def step_outputs(self, t_end, step_size):
        self.publish(self.core.evaluate(t_end))
