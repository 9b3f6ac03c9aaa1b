"""The sun's position: Vallado's low-precision algorithm, the paper's sun model.

Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., Algorithm 29 (SUN): mean
longitude and mean anomaly of the sun, the ecliptic longitude from the equation of centre, the
obliquity of the ecliptic, the distance in AU. Vallado quotes about 0.01 deg accuracy (1950-2050).
The result is referred to the mean equator and equinox of date, which differs from TEME by the
equation of the equinoxes (a few arcseconds); the tests measure the difference to an independent
library in TEME.
"""

import math

from ..common.constants import AU

_DEG = math.pi / 180.0


def sun_position_N(t_centuries):
    """[m] (x, y, z) position of the sun from the Earth's centre, in N (TEME), as 3 floats.

    ``t_centuries``: [century] Julian centuries since J2000.0 on the UT1 (= UTC here) scale.
    """
    t = t_centuries
    mean_longitude = (280.460 + 36000.771 * t) * _DEG
    mean_anomaly = (357.5291092 + 35999.05034 * t) * _DEG
    ecliptic_longitude = mean_longitude + (1.914666471 * math.sin(mean_anomaly)
                                           + 0.019994643 * math.sin(2.0 * mean_anomaly)) * _DEG
    obliquity = (23.439291 - 0.0130042 * t) * _DEG
    distance = (1.000140612 - 0.016708617 * math.cos(mean_anomaly)
                - 0.000139589 * math.cos(2.0 * mean_anomaly)) * AU
    cl, sl = math.cos(ecliptic_longitude), math.sin(ecliptic_longitude)
    return (distance * cl, distance * math.cos(obliquity) * sl, distance * math.sin(obliquity) * sl)
