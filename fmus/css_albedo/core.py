"""The CssAlbedo core: photodiode currents with Earth albedo for one spacecraft state.

Inputs are in N (TEME); the albedo map lives in the Earth-fixed frame E, reached from N by GMST.
"""

import math

import numpy as np

from ..common.attitude import mrp_to_dcm
from ..common.constants import AU, R_EARTH_MEAN
from ..common.earth import dcm_EN
from ..common.errors import ConfigError, require_finite
from ..common.state import Stateful
from .constellation import Constellation, in_field_of_view, tilted
from .maps import AlbedoMap, default_map

ALBEDO_MODELS = ("map", "lookup", "constant", "none")

OUTPUT_VECTORS = {
    "y_css_B": ("A", "CSS sun vector measurement sum_i I_i n_i (paper Eq. 25), in B"),
    "albedo_B": ("A", "albedo part of y_css_B, noise-free (for evaluation), in B"),
    "sHat_B": ("1", "true unit sun vector in B (for evaluation)"),
}


_MAP_FILES = {}                  # (path, mtime, size) -> AlbedoMap, see _map_file


def _map_file(name):
    """The AlbedoMap of a map file (a path or a catalogue name), read once per process and file
    version: the runs of a campaign in one worker share the map and its precomputed integrator
    (about 40 ms a run: the read and the per-cell geometry). A file changed on disk (another
    modification time or size) is read again; the maps are never modified after reading."""
    from .data import resolve

    path = resolve(name)
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    amap = _MAP_FILES.get(key)
    if amap is None:
        if len(_MAP_FILES) >= 8:
            _MAP_FILES.clear()
        amap = _MAP_FILES[key] = AlbedoMap.from_file(path)
    return amap


def make_albedo_map(albedo_model, albedo_map=None, albedo_constant=0.29, lookup_sky="clear",
                    lookup_season=3, say=print):
    """The :class:`AlbedoMap` an albedo model calls for, or ``None`` for model 'none'.

    ``albedo_map``: an AlbedoMap, a path or a catalogue name (model 'map'); when it is missing, the
    embedded Table-1 map is used and ``say`` is told so.
    """
    if albedo_model not in ALBEDO_MODELS:
        raise ConfigError(f"albedo_model={albedo_model!r}: choose one of {', '.join(ALBEDO_MODELS)}")
    if albedo_model == "none":
        return None
    if albedo_model == "constant":
        return AlbedoMap.constant(albedo_constant)
    if albedo_model == "lookup":
        return AlbedoMap.lookup_table(lookup_sky, int(lookup_season))
    if isinstance(albedo_map, AlbedoMap):
        return albedo_map
    if albedo_map:
        return _map_file(albedo_map)
    months = {1: 1, 2: 4, 3: 7, 4: 10}
    return default_map(months.get(int(lookup_season), 7), say=say)


NOISE_MODELS = ("absolute", "relative")


class CssAlbedoCore(Stateful):
    """Currents of a CSS constellation with albedo (paper Eq. 5-7, 25).

    ``CssAlbedoCore(constellation, albedo_map, planet_radius=R_EARTH_MEAN, noise_std=0.02, seed=0,
    noise_model="absolute", clip=True, i_sat_A=0.0)``: a :class:`Constellation`; an
    :class:`AlbedoMap` or ``None`` (no albedo); radius [m]; white noise per photodiode and sample;
    seed of the noise.
    ``noise_model``: "absolute" (the default): ``noise_std`` [A] on every photodiode, lit or not;
    "relative": ``noise_std`` [A] times I / I_max, a noise proportional to the photodiode's
    noise-free current I (none on a dark photodiode).
    ``clip``: a photodiode's current cannot be negative; after the noise it is clipped at 0 (as a
    real photodiode, and Basilisk's CSS model, are). ``i_sat_A`` [A] > 0: the current saturates
    there (0: no saturation). ``y_css_B`` is formed from the clipped currents.

    Calibration errors of the real photodiodes (the estimators know only the constellation
    file): ``scale_error_std`` (fraction), ``misalignment_std_deg`` [deg] and ``bias_std_A`` [A],
    1 sigma, drawn once per photodiode from the seed (a stream of its own, so that the noise is
    the same draw as without them; none drawn when all three are 0): the true scale
    scale (1 + ds), the true bias bias + b and the true normal, the nominal one tilted by two
    angles about the axes of :func:`~fmus.css_albedo.constellation.tangent_basis`, each
    N(0, (misalignment_std / sqrt 2)^2), so that the normal's direction error has the RMS
    ``misalignment_std_deg``. The true values are outputs (``scale_true``, ``bias_true``,
    ``normals_true_B``); ``y_css_B`` and ``albedo_B`` sum with the nominal normals, as the
    onboard software does.
    """

    STATE = ("rng", "values")

    def __init__(self, constellation, albedo_map, planet_radius=R_EARTH_MEAN, noise_std=0.02,
                 seed=0, noise_model="absolute", clip=True, i_sat_A=0.0, scale_error_std=0.0,
                 misalignment_std_deg=0.0, bias_std_A=0.0):
        if not isinstance(constellation, Constellation):
            raise ConfigError("constellation must be a Constellation")
        if not (planet_radius > 0.0 and math.isfinite(planet_radius)):
            raise ConfigError(f"planet_radius={planet_radius} m must be positive")
        if not (noise_std >= 0.0 and math.isfinite(noise_std)):
            raise ConfigError(f"noise_std={noise_std} A must be >= 0")
        if isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ConfigError(f"seed={seed!r} must be an integer >= 0")
        if noise_model not in NOISE_MODELS:
            raise ConfigError(f"noise_model={noise_model!r}: choose one of "
                              f"{', '.join(NOISE_MODELS)}")
        if not (i_sat_A >= 0.0 and math.isfinite(i_sat_A)):
            raise ConfigError(f"i_sat_A={i_sat_A} A must be >= 0 (0: no saturation)")
        self.noise_model = noise_model
        self.clip = bool(clip)
        self.i_sat = float(i_sat_A)
        self.constellation = constellation
        self.albedo_map = albedo_map
        self.integrator = None if albedo_map is None else albedo_map.integrator(planet_radius)
        self.planet_radius = float(planet_radius)
        self.noise_std = float(noise_std)
        self.rng = np.random.default_rng(int(seed))
        self._draw_calibration(int(seed), scale_error_std, misalignment_std_deg, bias_std_A)
        k = len(constellation)
        self.values = {"I": [0.0] * k, "I_albedo": [0.0] * k,
                       **{name: [0.0] * 3 for name in OUTPUT_VECTORS},
                       "scale_true": self.scale_true.tolist(), "bias_true": self.bias_true.tolist(),
                       "normals_true_B": self.normals_true.ravel().tolist()}

    def _draw_calibration(self, seed, scale_std, misalignment_std_deg, bias_std):
        """The true scale, bias and normals: the constellation's, with errors drawn when asked."""
        for name, value in (("scale_error_std", scale_std), ("misalignment_std_deg",
                                                              misalignment_std_deg),
                            ("bias_std_A", bias_std)):
            if not (value >= 0.0 and math.isfinite(value)):
                raise ConfigError(f"{name}={value} must be a finite number >= 0")
        c = self.constellation
        self.scale_true, self.bias_true, self.normals_true = c.scale, c.bias, c.normals_B
        self.calibrated = scale_std > 0.0 or misalignment_std_deg > 0.0 or bias_std > 0.0
        if not self.calibrated:
            return
        draw = np.random.default_rng(np.random.SeedSequence([seed, 0x43414C]))   # "CAL"
        k = len(c)
        self.scale_true = c.scale * (1.0 + scale_std * draw.standard_normal(k))
        self.bias_true = c.bias + bias_std * draw.standard_normal(k)
        angles = math.radians(misalignment_std_deg) / math.sqrt(2.0) \
            * draw.standard_normal((k, 2))
        self.normals_true = tilted(c.normals_B, angles)

    def evaluate(self, r_BN_N, r_SN_N, sigma_BN, shadow, gmst):
        """Currents [A] and vectors at one instant; draws the noise. Returns ``self.values``.

        ``r_BN_N``, ``r_SN_N`` [m]: spacecraft and sun from the Earth's centre in N; ``sigma_BN``;
        ``shadow`` (0..1) visible fraction of the sun; ``gmst`` [rad].
        """
        rx, ry, rz = r_BN_N
        sx, sy, sz = r_SN_N
        # one sum is finite when every input is (an overflow only sends it to the checks below)
        if not math.isfinite(rx + ry + rz + sx + sy + sz + sum(sigma_BN) + shadow + gmst):
            for name, value in (("r_BN_N", r_BN_N), ("r_SN_N", r_SN_N), ("sigma_BN", sigma_BN),
                                ("shadow", shadow), ("gmst", gmst)):
                require_finite(name, value)
        c = self.constellation
        r = np.asarray(r_BN_N, dtype=float)
        s = np.asarray(r_SN_N, dtype=float)
        to_sun = s - r
        d_sun = math.sqrt(to_sun @ to_sun)
        # no sun or no position outside the planet yet (an importer's start values of 0 before
        # the orbit's outputs arrive): no sun and no albedo, the noise still drawn
        placed = d_sun > 0.0 and float(s @ s) > 0.0 and float(r @ r) > self.planet_radius ** 2
        if placed:
            dcm_BN = mrp_to_dcm(sigma_BN)
            sHat_B = dcm_BN @ (to_sun / d_sun)
            direct = self._direct(sHat_B, min(1.0, max(0.0, shadow)), d_sun)
        else:
            sHat_B = np.zeros(3)
            direct = c.no_current
        if self.integrator is not None and placed:
            dcm = dcm_EN(gmst)
            normals_E = self.normals_true @ (dcm @ dcm_BN.T).T
            albedo = c.i_max * self.integrator.ratio(dcm @ r, dcm @ s, normals_E, c.cos_fov)
            albedo *= AU * AU / (s @ s)
        else:
            albedo = c.no_current
        current, albedo = self._scaled(direct, albedo)
        if self.noise_std > 0.0:
            draw = self.rng.standard_normal(len(c))
            if self.noise_model == "relative":
                draw *= current / c.i_max
            draw *= self.noise_std
            current += draw
        if self.clip:
            np.maximum(current, 0.0, out=current)
        if self.i_sat > 0.0:
            np.minimum(current, self.i_sat, out=current)
        out = self.values
        out["I"] = current.tolist()
        out["I_albedo"] = albedo.tolist()
        out["y_css_B"] = c.vector(current).tolist()
        out["albedo_B"] = c.vector(albedo).tolist()
        out["sHat_B"] = sHat_B.tolist()
        return out

    def _scaled(self, direct, albedo):
        """([A] (k,) currents, [A] (k,) albedo currents) through the true scale and bias; scale 1
        and bias 0 (the usual case, no calibration errors drawn) leave every value as it is:
        skipped."""
        c = self.constellation
        if self.calibrated or not c.unit_scale:
            albedo = self.scale_true * albedo
            current = self.scale_true * direct + albedo
        else:
            current = direct + albedo
        if self.calibrated or not c.no_bias:
            current = current + self.bias_true
        return current, albedo

    def _direct(self, sHat_B, shadow, d_sun):
        """[A] (k,) the direct-sun currents through the true normals (Eq. 5)."""
        if not self.calibrated:
            return self.constellation.direct(sHat_B, shadow, d_sun)
        c = self.normals_true @ sHat_B
        seen = in_field_of_view(c, self.constellation.cos_fov)
        return np.where(seen, self.constellation.i_max * c, 0.0) * (shadow * (AU / d_sun) ** 2)
