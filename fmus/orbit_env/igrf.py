"""IGRF-14 main field: a vectorised synthesis from the IAGA coefficients.

The coefficients (``data/IGRF14.shc``, IAGA Working Group V-MOD, doi:10.5281/zenodo.14012302) are
interpolated linearly in time between their 5-year epochs, the last interval (2025-2030) carrying
the predictive secular variation. IGRF-14 is defined from 1900.0 to 2030.0; outside that interval
:class:`IgrfRangeError` (set-up) or :class:`StepError` (during a run) is raised.

How it is evaluated. With u = r/a (a = 6371.2 km) the potential is
V = a * sum_n |u|^-(2n+1) H_n(u), where H_n(u) = |u|^n sum_m P_n^m(cos theta) (g cos m phi + h sin m phi)
is a homogeneous harmonic polynomial of degree n in (x, y, z): |u|^n sin^m(theta) {cos, sin}(m phi)
is Re/Im (x + i y)^m times |u|^(n-m), and the Schmidt functions are sin^m(theta) times a
polynomial in cos(theta) = z/|u| of degree n - m and of the parity of n - m. So
B = -grad V = -sum_n |u|^-(2n+1) [grad H_n(u) - (2n+1) H_n(u) u / |u|^2],
in which every monomial of degree d (of grad H_{d+1} or of H_d) carries the same weight |u|^-(2d+3).
At each point the cost is the 560 monomials x^i y^j z^k (i + j + k <= 13), and three small matrix
products, with no trigonometric function. The monomial coefficients are built exactly once.
"""

import hashlib
import math
import os
from functools import lru_cache
from pathlib import Path

import numpy as np
from numpy.polynomial import legendre as npleg
from numpy.polynomial import polynomial as nppoly

from ..common.arraycache import cached_arrays, user_folder
from ..common.constants import NANOTESLA, R_IGRF
from ..common.errors import ConfigError, StepError
from ..common.utc import julian_day_number

_DEFAULT_FILE = os.path.join(os.path.dirname(__file__), "data", "IGRF14.shc")
# read when the module is imported: inside an FMU the module may outlive the folder it came from
# (a host that frees an instance removes its extracted files; a later instance of the same build
# in that process reuses the imported module)
with open(_DEFAULT_FILE) as _f:
    _DEFAULT_TEXT = _f.read()


class IgrfRangeError(ConfigError):
    """An epoch outside the IGRF model's interval of validity."""


def _read_shc(path=None):
    """Epochs [year] (T,), degree n (K,), order m (K,), g (K, T) and h (K, T) [nT] of an .shc file
    (``None``: the bundled IGRF-14)."""
    if path is None:
        lines = _DEFAULT_TEXT.splitlines()
    else:
        with open(path) as f:
            lines = f.read().splitlines()
    rows = [line.split() for line in lines if line.strip() and not line.startswith("#")]
    header, epochs = rows[0], np.array([float(v) for v in rows[1]])
    n_max = int(header[1])
    g, h = {}, {}
    for row in rows[2:]:
        n, m = int(row[0]), int(row[1])
        (h if m < 0 else g)[(n, abs(m))] = np.array([float(v) for v in row[2:]])
    keys = [(n, m) for n in range(1, n_max + 1) for m in range(n + 1)]
    zeros = np.zeros(len(epochs))
    return (epochs, np.array([k[0] for k in keys]), np.array([k[1] for k in keys]),
            np.array([g[k] for k in keys]), np.array([h.get(k, zeros) for k in keys]))


def _monomials(n_max):
    """Exponents (M, 3) of all monomials of degree <= n_max, ordered by degree."""
    return [(i, j, d - i - j) for d in range(n_max + 1) for i in range(d, -1, -1)
            for j in range(d - i, -1, -1)]


def _harmonic_polynomials(n, m):
    """Monomial coefficients {(i, j, k): c} of |u|^n P_n^m(cos t) cos(m p) and ... sin(m p)."""
    p_n = npleg.leg2poly([0.0] * n + [1.0])
    q = nppoly.polyder(p_n, m) if m else p_n
    q = q * math.sqrt((1.0 if m == 0 else 2.0) * math.factorial(n - m) / math.factorial(n + m))
    # (x + i y)^m = sum_l C(m, l) x^(m-l) (i y)^l
    xy = {}
    for l in range(m + 1):
        xy[(m - l, l)] = math.comb(m, l) * (1j ** l)
    cos_part, sin_part = {}, {}
    for j, qj in enumerate(q):
        if qj == 0.0 or (n - m - j) % 2:
            continue
        k = (n - m - j) // 2      # |u|^(2k) = (x^2 + y^2 + z^2)^k
        for a in range(k + 1):
            for b in range(k - a + 1):
                c = k - a - b
                multinomial = math.factorial(k) // (math.factorial(a) * math.factorial(b)
                                                    * math.factorial(c))
                for (ex, ey), cxy in xy.items():
                    key = (ex + 2 * a, ey + 2 * b, j + 2 * c)
                    value = qj * multinomial * cxy
                    cos_part[key] = cos_part.get(key, 0.0) + value.real
                    sin_part[key] = sin_part.get(key, 0.0) + value.imag
    return cos_part, sin_part


def _source_digest():
    """SHA-256 of this module's source, read at import (an FMU's extraction folder may be gone
    later); None if it cannot be read."""
    try:
        return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    except OSError:
        return None


_SOURCE_DIGEST = _source_digest()


@lru_cache(maxsize=4)
def _synthesis_matrix(n_max, terms):
    """(4 M, 2 K) map from [g; h] to the monomial coefficients of [-grad_x, -grad_y, -grad_z, (2n+1) H],
    and the monomials' exponents (M, 3).

    ``terms``: tuple of (n, m) in coefficient order. Built once per process, and kept on disk
    (:mod:`fmus.common.arraycache`) under a digest of ``n_max``, ``terms`` and this module's
    source: building it took 0.08-0.15 s of every run's start-up.
    """
    if _SOURCE_DIGEST is None:
        matrix, monomials = _build_synthesis(n_max, terms)
        return matrix, [tuple(e) for e in monomials.tolist()]
    digest = hashlib.sha256(repr((n_max, terms, _SOURCE_DIGEST)).encode())
    path = user_folder("igrf") / f"synthesis-{digest.hexdigest()[:20]}.npz"

    def valid(arrays):
        return {"matrix", "monomials"} <= set(arrays) and arrays["matrix"].shape[1] == 2 * len(terms)

    arrays = cached_arrays(path, lambda: dict(zip(("matrix", "monomials"),
                                                   _build_synthesis(n_max, terms))), valid)
    return arrays["matrix"], [tuple(e) for e in arrays["monomials"].tolist()]


def _build_synthesis(n_max, terms):
    """(the synthesis matrix, the monomials (M, 3)) of :func:`_synthesis_matrix`."""
    monos = _monomials(n_max)
    index = {e: i for i, e in enumerate(monos)}
    n_mono, k = len(monos), len(terms)
    out = np.zeros((4, n_mono, 2 * k))
    for col, (n, m) in enumerate(terms):
        for part, poly in enumerate(_harmonic_polynomials(n, m)):
            c = col + part * k
            for (i, j, l), value in poly.items():
                if value == 0.0:
                    continue
                out[3, index[(i, j, l)], c] += (2 * n + 1) * value
                if i:
                    out[0, index[(i - 1, j, l)], c] -= i * value
                if j:
                    out[1, index[(i, j - 1, l)], c] -= j * value
                if l:
                    out[2, index[(i, j, l - 1)], c] -= l * value
    return out.reshape(4 * n_mono, 2 * k), np.array(monos, dtype=np.int64).reshape(-1, 3)


class Igrf:
    """The IGRF field model. ``Igrf(path=None)`` reads the bundled IGRF-14 coefficients."""

    def __init__(self, path=None):
        epochs, self.n, self.m, self._g, self._h = _read_shc(path)
        self.first_year, self.last_year = float(epochs[0]), float(epochs[-1])
        #: [day] Julian dates of 1 January of each epoch year
        self._epoch_jd = np.array([julian_day_number(int(y), 1, 1) - 0.5 for y in epochs])
        self.n_max = int(self.n.max())
        terms = tuple(zip(self.n.tolist(), self.m.tolist()))
        self._synthesis, monos = _synthesis_matrix(self.n_max, terms)
        exps = np.array(monos)
        self._n_mono = len(monos)
        size = self.n_max + 1
        self._exponents = np.arange(size, dtype=float)
        self._exps = exps
        self._interval = None
        self._lo = self._hi = None

    def check_epoch(self, jd, fr=0.0, name="epoch_utc"):
        """Raise :class:`IgrfRangeError` naming ``name`` if the Julian date is outside the model."""
        t = jd + fr
        if not (self._epoch_jd[0] <= t <= self._epoch_jd[-1]):
            year = 2000.0 + (t - 2451544.5) / 365.25
            raise IgrfRangeError(
                f"{name} (about {year:.2f}) is outside IGRF-14's validity, "
                f"{self.first_year:.1f} to {self.last_year:.1f}: choose an epoch inside it")

    def _select_interval(self, jd, fr):
        e = self._epoch_jd
        t = jd + fr
        if not (e[0] <= t <= e[-1]):
            raise StepError(f"time JD {t:.5f} is outside IGRF-14's validity "
                            f"({self.first_year:.1f}-{self.last_year:.1f})")
        i = min(int(np.searchsorted(e, t, side="right")) - 1, len(e) - 2)
        coef0 = np.concatenate([self._g[:, i], self._h[:, i]])
        coef1 = np.concatenate([self._g[:, i + 1], self._h[:, i + 1]])
        span = e[i + 1] - e[i]
        a0 = (self._synthesis @ coef0).reshape(4, self._n_mono)
        adot = ((self._synthesis @ (coef1 - coef0)) / span).reshape(4, self._n_mono)
        stacked = np.vstack([a0, adot])          # (8, M): value at t0, rate per day
        size = self.n_max + 1
        dense = np.zeros((8, size, size, size))
        dense[:, self._exps[:, 0], self._exps[:, 1], self._exps[:, 2]] = stacked
        self._dense = dense.reshape(8 * size * size, size)
        self._interval = i
        self._t0 = e[i]
        self._lo, self._hi = e[i], e[i + 1]

    def coefficients(self, jd, fr=0.0):
        """Gauss coefficients g, h [nT], each (K,), at a two-part Julian date (linear in time)."""
        e = self._epoch_jd
        t = jd + fr
        if not (e[0] <= t <= e[-1]):
            raise StepError(f"time JD {t:.5f} is outside IGRF-14's validity")
        i = min(int(np.searchsorted(e, t, side="right")) - 1, len(e) - 2)
        w = ((jd - e[i]) + fr) / (e[i + 1] - e[i])
        return ((1 - w) * self._g[:, i] + w * self._g[:, i + 1],
                (1 - w) * self._h[:, i] + w * self._h[:, i + 1])

    def field_E(self, r_E, jd, fr=0.0):
        """[T] (3,) geocentric field vector in the Earth-fixed frame.

        ``r_E``: [m] (3,) position in the Earth-fixed frame; ``jd``, ``fr``: [day] two-part Julian date.
        """
        return np.array(self.field_E_tuple(r_E, jd, fr))

    def field_E_tuple(self, r_E, jd, fr=0.0):
        """As :meth:`field_E`, returned as a tuple of 3 floats [T] (the fast path of the FMU core)."""
        t = jd + fr
        if self._lo is None or not (self._lo <= t <= self._hi):
            self._select_interval(jd, fr)
        dt = (jd - self._t0) + fr
        x, y, z = r_E[0] / R_IGRF, r_E[1] / R_IGRF, r_E[2] / R_IGRF
        u2 = x * x + y * y + z * z
        if u2 == 0.0:
            raise StepError("IGRF field requested at the Earth's centre")
        inv_u2 = 1.0 / u2
        # x^i y^j z^k |u|^-(2(i+j+k)) = X^i Y^j Z^k with X = x/|u|^2: contract one axis at a time
        powers = np.array([[x * inv_u2], [y * inv_u2], [z * inv_u2]]) ** self._exponents
        size = self.n_max + 1
        s = np.dot(np.dot(np.dot(self._dense, powers[2]).reshape(8 * size, size), powers[1])
                   .reshape(8, size), powers[0])   # (8,): value at t0, then rate per day
        scale = inv_u2 / math.sqrt(u2) * NANOTESLA
        b0, b1, b2, b3 = (s[:4] + dt * s[4:]).tolist()
        return ((b0 + b3 * x) * scale, (b1 + b3 * y) * scale, (b2 + b3 * z) * scale)

    def spherical_components(self, r_E, jd, fr=0.0):
        """[nT] (B_r, B_theta, B_phi): radial (up), colatitude (south) and east components at ``r_E``."""
        b_E = self.field_E(r_E, jd, fr) / NANOTESLA
        x, y, z = r_E
        rho = math.hypot(x, y)
        r = math.sqrt(rho * rho + z * z)
        cos_t, sin_t = z / r, rho / r
        cos_p, sin_p = (x / rho, y / rho) if rho > 0 else (1.0, 0.0)
        e_r = np.array([sin_t * cos_p, sin_t * sin_p, cos_t])
        e_t = np.array([cos_t * cos_p, cos_t * sin_p, -sin_t])
        e_p = np.array([-sin_p, cos_p, 0.0])
        return float(b_E @ e_r), float(b_E @ e_t), float(b_E @ e_p)
