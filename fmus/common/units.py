"""The project's units: one registry for every FMU's modelDescription.xml.

Each unit is given by its exponents of the SI base units (and rad, as FMI 2 allows) and a factor:
value_in_base = factor * value. A unit with exponents None has no SI form (a square root of a
second, say) and is declared by name only.
"""

import math

# name: ({base: exponent}, factor)
UNITS = {
    "1": ({}, 1.0),
    "m": ({"m": 1}, 1.0),
    "km": ({"m": 1}, 1000.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "s": ({"s": 1}, 1.0),
    "d": ({"s": 1}, 86400.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rad2/s2": ({"rad": 2, "s": -2}, 1.0),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0),
    "rad/s/s0.5": (None, 1.0),                 # rad s^-1.5: no integer-exponent form
    "1/s0.5": (None, 1.0),                     # s^-0.5 (a random walk density of a ratio)
    "T": ({"kg": 1, "s": -2, "A": -1}, 1.0),
    "A": ({"A": 1}, 1.0),
    "A2": ({"A": 2}, 1.0),
    "A/s": ({"A": 1, "s": -1}, 1.0),
    "A2/s": ({"A": 2, "s": -1}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "1/earth_radii": ({"m": -1}, 1.0 / 6_378_135.0),   # SGP4's B* (WGS-72 radius)
}


def unit_of_description(description):
    """The unit a variable description starts with, '[m] ...' -> 'm'; '' if none."""
    text = description or ""
    if text.startswith("[") and "]" in text:
        return text[1:text.index("]")]
    return ""
