"""Conical Earth shadow: the fraction of the solar disc a spacecraft sees (umbra 0, penumbra, 1 sunlit).

The sun and the Earth are discs of apparent radii a and b seen from the spacecraft, their centres
c apart; the visible fraction of the sun is 1 - (overlap area) / (pi a^2) (Montenbruck & Gill,
*Satellite Orbits*, Sec. 3.4.2, the conical model, here written for the overlap of two discs).
"""

import math

from ..common.constants import R_EARTH_EQUATORIAL, R_SUN


def shadow_fraction(r_BN_N, r_SN_N, radius_planet=R_EARTH_EQUATORIAL, radius_sun=R_SUN):
    """[-] visible fraction of the solar disc, in [0, 1] (0 in umbra, 1 in full sun).

    ``r_BN_N``: [m] (3,) spacecraft position from the planet's centre; ``r_SN_N``: [m] (3,) sun
    position from the planet's centre; radii [m].
    """
    x, y, z = r_BN_N
    dx, dy, dz = r_SN_N[0] - x, r_SN_N[1] - y, r_SN_N[2] - z
    r_sc = math.sqrt(x * x + y * y + z * z)
    d_sun = math.sqrt(dx * dx + dy * dy + dz * dz)
    if r_sc <= radius_planet:
        return 0.0
    a = math.asin(min(1.0, radius_sun / d_sun))
    b = math.asin(radius_planet / r_sc)
    cos_c = -(x * dx + y * dy + z * dz) / (r_sc * d_sun)
    c = math.acos(max(-1.0, min(1.0, cos_c)))
    if c >= a + b:
        return 1.0
    if c <= b - a:
        return 0.0                      # umbra: the Earth covers the whole sun
    if c <= a - b:
        return 1.0 - (b * b) / (a * a)  # annular: the Earth inside the solar disc
    # partial overlap of two discs (radii a, b, centres c apart)
    x_chord = (c * c + a * a - b * b) / (2.0 * c)
    y_chord = math.sqrt(max(0.0, a * a - x_chord * x_chord))
    area = (a * a * math.acos(max(-1.0, min(1.0, x_chord / a)))
            + b * b * math.acos(max(-1.0, min(1.0, (c - x_chord) / b))) - c * y_chord)
    return max(0.0, min(1.0, 1.0 - area / (math.pi * a * a)))
