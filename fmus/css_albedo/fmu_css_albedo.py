"""CssAlbedo FMU: coarse-sun-sensor currents with Earth albedo summed over a map (paper Eq. 5-7, 25).

The constellation is fixed when the FMU is built (``resources/css_constellation.toml``); an albedo
map may be bundled (``resources/albedo_map.*``) or named at run time (``albedo_map_file``). The
slave only maps variables; the physics is in :mod:`fmus.css_albedo.core`.
"""

from pathlib import Path

from fmus.common.constants import R_EARTH_MEAN
from fmus.css_albedo.constellation import Constellation
from fmus.css_albedo.core import (ALBEDO_MODELS, NOISE_MODELS, OUTPUT_VECTORS, CssAlbedoCore,
                                  make_albedo_map)
from fmus.slavekit import CoreSlave, Status

CONSTELLATION_FILE = "css_constellation.toml"
MAP_STEM = "albedo_map"


def bundled(resources, name):
    """Path of a file bundled in the FMU's resources folder, or None."""
    if not resources:
        return None
    path = Path(resources) / name
    return path if path.is_file() else None


def bundled_constellation(resources):
    """The constellation bundled in an FMU's resources, or the default one."""
    path = bundled(resources, CONSTELLATION_FILE)
    return Constellation.from_toml(path) if path else Constellation.default()


def bundled_map(resources):
    if not resources:
        return None
    found = sorted(Path(resources).glob(MAP_STEM + ".*"))
    return found[0] if found else None


class CssAlbedo(CoreSlave):
    """Albedo-interfered CSS constellation."""

    description = ("Coarse sun sensor currents with Earth albedo summed over a CERES grid "
                   "(Cilden-Guler et al. Eq. 5-7, 25)")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.constellation = bundled_constellation(self.resources)
        k = len(self.constellation)
        self.add_param("albedo_model", "map", description="albedo model: map (albedo_map_file, "
                       "else the bundled map, else the embedded Table 1), lookup (the paper's "
                       "Table 1/2), constant (albedo_constant) or none", choices=ALBEDO_MODELS)
        self.add_param("albedo_map_file", "", description="albedo map file or catalogue name "
                       "(albedo-cosim data list); empty: the bundled map")
        self.add_param("albedo_constant", 0.29, "1", "albedo of the constant model", minimum=0.0,
                       maximum=1.0)
        self.add_param("lookup_sky", "clear", description="lookup table sky: clear (Table 1) "
                       "or all (Table 2)", choices=("clear", "all"))
        self.add_param("lookup_season", 3, description="lookup season 1 DJF, 2 MAM, 3 JJA, 4 SON",
                       minimum=1, maximum=4)
        self.add_param("planet_radius", R_EARTH_MEAN, "m", "radius of the spherical planet",
                       minimum=0.0)
        self.add_param("noise_std", 0.02, "A", "photodiode white noise, 1 sigma per sample (with "
                       "noise_model relative: at I = I_max, scaled by I / I_max)", minimum=0.0)
        self.add_param("noise_model", "absolute", description="absolute (noise_std on every "
                       "photodiode) or relative (proportional to the noise-free "
                       "current, none on a dark photodiode)", choices=NOISE_MODELS)
        self.add_param("clip_at_zero", True, description="clip each current at 0 after the noise "
                       "(a photodiode cannot deliver a negative current)")
        self.add_param("i_sat_A", 0.0, "A", "saturation current of a photodiode (0: none)",
                       minimum=0.0)
        self.add_param("seed", 0, description="seed of the photodiode noise (and of the "
                       "calibration errors)", minimum=0)
        self.add_param("scale_error_std", 0.0, "1", "scale-factor error of each photodiode, 1 "
                       "sigma, drawn once from the seed", minimum=0.0)
        self.add_param("misalignment_std_deg", 0.0, "deg", "misalignment of each photodiode's "
                       "normal (RMS of its direction error), drawn once from the seed",
                       minimum=0.0)
        self.add_param("bias_std_A", 0.0, "A", "bias of each photodiode, 1 sigma, drawn once "
                       "from the seed", minimum=0.0)
        self.add_input("r_BN_N", 3, "m", "spacecraft position in N (TEME)", start=[7.1e6, 0.0, 0.0])
        self.add_input("r_SN_N", 3, "m", "sun position from the Earth's centre in N",
                       start=[1.496e11, 0.0, 0.0])
        self.add_input("sigma_BN", 3, "1", "attitude MRP of B relative to N")
        self.add_input("shadow", 1, "1", "visible fraction of the solar disc", start=1.0)
        self.add_input("gmst", 1, "rad", "Greenwich mean sidereal time")
        names = self.constellation.names
        self.add_output("I", k, "A", "measured photodiode current", axes=False)
        self.add_output("I_albedo", k, "A", "noise-free albedo part of the current", axes=False)
        for name, (unit, text) in OUTPUT_VECTORS.items():
            self.add_output(name, 3, unit, text)
        self.add_output("scale_true", k, "1", "true scale factor of each photodiode (with its "
                        "drawn error)", axes=False)
        self.add_output("bias_true", k, "A", "true bias of each photodiode (with its drawn error)",
                        axes=False)
        self.add_output("normals_true_B", 0, "1", "true unit normal of each photodiode (with its "
                        "drawn misalignment), in B", shape=(k, 3))
        self.photodiode_names = names

    def make_core(self):
        p = self.params
        amap = make_albedo_map(
            p["albedo_model"], p["albedo_map_file"] or bundled_map(self.resources),
            p["albedo_constant"], p["lookup_sky"], p["lookup_season"],
            say=lambda line: self.log(line, Status.warning))
        return CssAlbedoCore(self.constellation, amap, p["planet_radius"], p["noise_std"],
                             p["seed"], p["noise_model"], p["clip_at_zero"], p["i_sat_A"],
                             p["scale_error_std"], p["misalignment_std_deg"], p["bias_std_A"])

    def _evaluate(self):
        i = self.inputs
        self.publish(self.core.evaluate(i["r_BN_N"], i["r_SN_N"], i["sigma_BN"], i["shadow"][0],
                                        i["gmst"][0]))

    def initial_outputs(self):
        # Masters that do not pass outputs along during initialisation (libcosim, FMPy's
        # simulate_ssp) leave the position inputs at 0 here; the first step then has real ones
        i = self.inputs
        r2 = sum(v * v for v in i["r_BN_N"])
        if sum(v * v for v in i["r_SN_N"]) == 0.0 or r2 <= self.params["planet_radius"] ** 2:
            self.publish({name: self.core.values[name] for name in ("scale_true", "bias_true",
                                                                    "normals_true_B")})
            self.log("initial inputs r_BN_N / r_SN_N are not a position outside the planet yet; "
                     "the outputs start at 0 and are computed from the first step on",
                     Status.warning)
            return
        self._evaluate()

    def step_outputs(self, t_end, step_size):
        self._evaluate()
