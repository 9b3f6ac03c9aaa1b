"""Physical constants, SI units, each with its source.

Names carry a unit suffix only where the unit is not SI.
"""

#: [m] astronomical unit (IAU 2012 Resolution B2, exact).
AU = 149_597_870_700.0

#: [m] IUGG mean Earth radius R1 (Moritz 2000, Geodetic Reference System 1980).
#: Default planet radius of the albedo integral (a spherical planet).
R_EARTH_MEAN = 6_371_008.8

#: [m] WGS-84 equatorial Earth radius (NIMA TR8350.2). Used for the shadow cone.
R_EARTH_EQUATORIAL = 6_378_137.0

#: [m] IGRF reference radius (IAGA, IGRF-14 release notes).
R_IGRF = 6_371_200.0

#: [m] nominal solar radius (IAU 2015 Resolution B3).
R_SUN = 695_700_000.0

#: [W/m^2] solar constant at 1 AU used by the paper (Cilden-Guler et al., Sec. II.A).
SOLAR_CONSTANT = 1366.1

#: [s] seconds per day.
DAY = 86_400.0

#: [-] Julian date of J2000.0 (2000-01-01 12:00 TT; used here on the UTC/UT1 scale).
JD_J2000 = 2_451_545.0

#: [day] days per Julian century.
JULIAN_CENTURY = 36_525.0

#: [T] one nanotesla.
NANOTESLA = 1e-9
