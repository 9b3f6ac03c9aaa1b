"""The CSS constellation: photodiodes with normals, fields of view and full-sun currents.

Paper Eq. 5-7 for one photodiode with unit normal n (in B), half field of view D and full-sun
current I_max, for the unit sun vector s (in B), the shadow factor f (0..1) and the distance
d_sun from the spacecraft to the sun:

    I_d     = I_max (AU / d_sun)^2 f (s . n)    if s . n > 0 and s . n >= cos D, else 0   (Eq. 5)
    I_alpha = I_max (AU / d_sunP)^2 ratio        ratio from the albedo integral           (Eq. 6)
    I       = scale (I_d + I_alpha) + bias + e,  e ~ N(0, noise_std^2)                    (Eq. 7)

with F_sun / F_cal = (AU / d)^2 (the photodiodes are calibrated to I_max in full sun at 1 AU).
The platform's sun vector measurement is y_css = sum_i I_i n_i (Eq. 25).

A constellation file (TOML) holds one ``[[photodiode]]`` table per photodiode:
``normal_B = [x, y, z]`` (a unit vector), ``fov_deg``, ``i_max_A`` and, optionally,
``bias_A`` (default 0), ``scale`` (default 1) and ``name``.
"""

import math
import tomllib
from pathlib import Path

import numpy as np

from ..common.constants import AU
from ..common.errors import ConfigError

HERE = Path(__file__).resolve().parent / "constellations"

#: bundled constellations: name -> file
BUILTIN = {
    "paper-6x4": HERE / "paper_6x4.toml",
    "one-per-face": HERE / "one_per_face.toml",
}


def in_field_of_view(c, cos_fov):
    """The cosine-and-FOV law's cut-off, the one test every model of the project uses: a
    photodiode sees a source at cosine ``c`` = n . s from its normal when c > 0 and
    c >= cos(half field of view). Works on floats and on numpy arrays alike."""
    return (c > 0.0) & (c >= cos_fov)


class ConstellationError(ConfigError):
    """A constellation file or table is malformed; the message names the photodiode and field."""


class Constellation:
    """Photodiodes of a CSS platform set.

    Attributes (k photodiodes): ``normals_B`` (k, 3) unit normals in B; ``fov`` [rad] (k,) half
    fields of view; ``cos_fov`` (k,); ``i_max`` [A] (k,); ``bias`` [A] (k,); ``scale`` (k,);
    ``names`` (k,) labels; ``unit_scale``, ``no_bias``: every scale 1, every bias 0.
    """

    def __init__(self, photodiodes, name="", source=""):
        if not photodiodes:
            raise ConstellationError(f"{source or 'constellation'}: no [[photodiode]] tables")
        normals, fov, i_max, bias, scale, names = [], [], [], [], [], []
        for i, pd in enumerate(photodiodes):
            where = f"{source or 'constellation'}: photodiode {i + 1}"
            unknown = set(pd) - {"normal_B", "fov_deg", "i_max_A", "bias_A", "scale", "name"}
            if unknown:
                raise ConstellationError(f"{where}: unknown field(s) {sorted(unknown)}; known: "
                                         "normal_B, fov_deg, i_max_A, bias_A, scale, name")
            for field in ("normal_B", "fov_deg", "i_max_A"):
                if field not in pd:
                    raise ConstellationError(f"{where}: missing {field}")
            try:
                n = np.array(pd["normal_B"], dtype=float)
            except (TypeError, ValueError):
                raise ConstellationError(f"{where}: normal_B must be three numbers") from None
            if n.shape != (3,) or not np.all(np.isfinite(n)):
                raise ConstellationError(f"{where}: normal_B must be three finite numbers, got "
                                         f"{pd['normal_B']!r}")
            norm = float(np.linalg.norm(n))
            if abs(norm - 1.0) > 1e-6:
                raise ConstellationError(f"{where}: normal_B = {n.tolist()} has norm {norm:.6g}; "
                                         "it must be a unit vector (zero is not allowed)")
            f = float(pd["fov_deg"])
            if not (0.0 < f <= 180.0):
                raise ConstellationError(f"{where}: fov_deg = {f} is outside (0, 180]: the half "
                                         "field of view, in degrees")
            imax = float(pd["i_max_A"])
            if not (imax > 0.0 and math.isfinite(imax)):
                raise ConstellationError(f"{where}: i_max_A = {imax} must be a positive current")
            sc = float(pd.get("scale", 1.0))
            b = float(pd.get("bias_A", 0.0))
            if not (math.isfinite(sc) and math.isfinite(b)):
                raise ConstellationError(f"{where}: scale and bias_A must be finite")
            normals.append(n / norm)
            fov.append(math.radians(f))
            i_max.append(imax)
            bias.append(b)
            scale.append(sc)
            names.append(str(pd.get("name", f"css{i + 1}")))
        self.normals_B = np.array(normals)
        self.fov = np.array(fov)
        self.cos_fov = np.cos(self.fov)
        self.i_max = np.array(i_max)
        self.bias = np.array(bias)
        self.scale = np.array(scale)
        # the usual case, which the CSS core's step skips: scale 1, bias 0
        self.unit_scale = bool(np.all(self.scale == 1.0))
        self.no_bias = bool(np.all(self.bias == 0.0))
        self.no_current = np.zeros(len(names))        # [A] (k,) read-only zeros
        self.no_current.flags.writeable = False
        self.names = names
        self.name = name
        self.source = source

    def __len__(self):
        return len(self.names)

    def __repr__(self):
        return f"Constellation({self.name!r}, {len(self)} photodiodes)"

    @classmethod
    def from_toml(cls, path):
        """Read a constellation file; ``path`` may be a bundled name ('paper-6x4', 'one-per-face')."""
        path = BUILTIN.get(str(path), path)
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except OSError as exc:
            raise ConstellationError(f"{path}: cannot read the constellation file ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConstellationError(f"{path}: not valid TOML ({exc})") from None
        return cls(data.get("photodiode", []), name=data.get("name", path.stem), source=str(path))

    @classmethod
    def default(cls):
        """The paper-like default: CSS platforms on all six faces, four photodiodes each."""
        return cls.from_toml(BUILTIN["paper-6x4"])

    # --- Eq. 5 and Eq. 25 --------------------------------------------------------------------------
    def direct(self, sHat_B, shadow=1.0, sun_distance=AU):
        """[A] (k,) noise-free direct-sun currents I_d (Eq. 5) for the unit sun vector ``sHat_B``."""
        c = self.normals_B @ np.asarray(sHat_B, dtype=float)
        seen = in_field_of_view(c, self.cos_fov)
        return np.where(seen, self.i_max * c, 0.0) * (shadow * (AU / sun_distance) ** 2)

    def vector(self, currents):
        """[A] (3,) the platform's sun vector measurement y_css = sum_i I_i n_i (Eq. 25)."""
        return np.asarray(currents, dtype=float) @ self.normals_B

    def to_toml(self):
        """The constellation as TOML text (the format ``from_toml`` reads)."""
        lines = [f'name = "{self.name}"', ""]
        for i in range(len(self)):
            n = ", ".join(f"{v:.15g}" for v in self.normals_B[i])
            lines += ["[[photodiode]]", f'name = "{self.names[i]}"', f"normal_B = [{n}]",
                      f"fov_deg = {math.degrees(self.fov[i]):.15g}", f"i_max_A = {self.i_max[i]:.15g}"]
            if self.bias[i]:
                lines.append(f"bias_A = {self.bias[i]:.15g}")
            if self.scale[i] != 1.0:
                lines.append(f"scale = {self.scale[i]:.15g}")
            lines.append("")
        return "\n".join(lines)


def tangent_basis(normals):
    """(t1 (k, 3), t2 (k, 3)): two unit vectors orthogonal to each unit normal (k, 3) and to each
    other, t1 = n x e / |n x e| with e the coordinate axis least aligned with n, t2 = n x t1: the
    axes of a photodiode's two misalignment angles (the truth's and the estimators' alike)."""
    n = np.asarray(normals, dtype=float)
    e = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = np.cross(n, e)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return t1, np.cross(n, t1)


def tilted(normals, angles):
    """(k, 3) the unit normals turned by the small rotations a1 t1 + a2 t2 (``angles`` (k, 2)
    [rad] about the axes of :func:`tangent_basis`): n cos|a| + (a_hat x n) sin|a|, exact."""
    n = np.asarray(normals, dtype=float)
    t1, t2 = tangent_basis(n)
    r = angles[:, :1] * t1 + angles[:, 1:2] * t2                 # rotation vectors, normal to n
    size = np.linalg.norm(r, axis=1)[:, None]
    axis = np.divide(r, size, out=np.zeros_like(r), where=size > 0.0)
    return n * np.cos(size) + np.cross(axis, n) * np.sin(size)


def platform_layout(tilt_deg=30.0, fov_deg=60.0, i_max_A=1.0):
    """Photodiode tables for CSS platforms on the six faces (+x, +y, +z, -x, -y, -z: faces 1-6).

    Each platform holds four photodiodes whose normals are the face normal tilted by ``tilt_deg``
    towards +p1, +p2, -p1 and -p2 (CSS-1..4), with (p1, p2) the face's in-plane axes in the order
    x -> y -> z -> x. This is our reading of the paper's Fig. 10 (which gives no angle): 30 deg.
    """
    faces = [np.array(v, dtype=float) for v in
             ([1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1])]
    axes = {0: (1, 2), 1: (2, 0), 2: (0, 1)}
    t = math.radians(tilt_deg)
    out = []
    for face, n in enumerate(faces, start=1):
        axis = int(np.flatnonzero(n)[0])
        p1, p2 = np.eye(3)[axes[axis][0]], np.eye(3)[axes[axis][1]]
        for css, direction in enumerate((p1, p2, -p1, -p2), start=1):
            normal = math.cos(t) * n + math.sin(t) * direction
            out.append({"name": f"face{face}-css{css}", "normal_B": normal.tolist(),
                        "fov_deg": fov_deg, "i_max_A": i_max_A})
    return out
