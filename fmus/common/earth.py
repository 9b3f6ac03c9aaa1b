"""Earth rotation: Greenwich mean sidereal time and the TEME <-> Earth-fixed rotation.

N is TEME (the frame SGP4 works in); E is Earth-fixed (pseudo Earth-fixed: polar motion ignored).
"""

import math

import numpy as np

from .constants import DAY, JD_J2000, JULIAN_CENTURY

_TWO_PI = 2.0 * math.pi


def gmst(jd, fr=0.0):
    """[rad] Greenwich mean sidereal time, IAU-82 (Vallado, 4th ed., Eq. 3-47), in [0, 2 pi).

    ``jd``, ``fr``: two-part Julian date on the UT1 scale [day] (UTC is used for UT1 here).
    This is the angle between TEME's x axis and Greenwich that SGP4's frame is defined with.
    """
    t = ((jd - JD_J2000) + fr) / JULIAN_CENTURY
    seconds = (67310.54841 + 8640184.812866 * t + 0.093104 * t * t - 6.2e-6 * t * t * t)
    # 3155760000 s * T is the elapsed days in seconds; only its fraction of a day matters
    seconds += ((jd - JD_J2000) % 1.0 + fr % 1.0) * DAY
    return (seconds % DAY) / DAY * _TWO_PI


def dcm_EN(theta):
    """[-] (3, 3) rotation taking TEME (N) components to Earth-fixed (E) components.

    ``theta``: [rad] Greenwich mean sidereal time (:func:`gmst`).
    """
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
