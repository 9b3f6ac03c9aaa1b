"""The onboard albedo model: the albedo current each photodiode would receive at an attitude, and
its attitude Jacobian, from one sum over the cells of an onboard albedo grid.

For photodiode i (normal n_i in B, half field of view D_i, gain g_i = scale_i I_max,i (AU/d_s)^2
with d_s the Sun's distance from the Earth) and the grid cells c that are sunlit and seen from the
spacecraft,

    I_alb,i = g_i sum_c a_c f_i(x_ci),      x_ci = n_i . u_c,   u_c = [BN] u_c^N

u_c the unit vector from the spacecraft to the cell (in B) and a_c = alpha_c dA_c / pi
cos(sun at the cell) cos(spacecraft at the cell) / d_c^2 the attitude-free part of the albedo
integral (paper Eq. 3-4, 6; the same terms as :mod:`fmus.css_albedo.integral`). The cosine-and-FOV
law f(x) = x for x >= cos D, else 0, jumps by cos D at the field-of-view edge, so that a sum over
cells is a staircase in the attitude; the onboard model uses f(x) = x r(t) with the smooth step
r(t) = 3 t^2 - 2 t^3, t = (x - cos(D + e/2)) / (cos(D - e/2) - cos(D + e/2)) clipped to [0, 1],
over ``edge_deg`` = e of angle centred on the edge. The sum is then continuously differentiable in
the attitude, the integral the same to first order in the step's width, and its derivative carries
the edge's contribution (a linear ramp would leave kinks, at which finite differences and the
derivative disagree).

The attitude enters only through u_c = [BN] u_c^N, and d(n . [BN] u^N)/d sigma = n^T [u x] G with
G = 4 B(sigma)^T / (1 + |sigma|^2)^2, so

    d I_alb,i / d sigma = n_i^T [w_i x] G,    w_i = g_i sum_c a_c f_i'(x_ci) u_c

the same cell sum with f' in place of f: the Jacobian costs one more (k x m) by (m x 3) product.

The onboard grid is a coarse one (default 2 x 2 deg: 0.1 ms a call for 24 photodiodes here);
the truth CssAlbedo uses the CERES 1 x 1 map.
"""

import math

import numpy as np

from ..common.attitude import mrp_to_dcm
from ..common.constants import AU, R_EARTH_MEAN
from ..common.earth import dcm_EN
from ..common.errors import ConfigError
from ..css_albedo.maps import AlbedoMap

ONBOARD_MODELS = ("lookup", "constant", "map")


class OnboardAlbedoError(ConfigError):
    """An onboard albedo model that cannot be built; the message names the parameter."""


def coarsened(albedo_map, grid_deg):
    """``albedo_map`` averaged onto a grid of ``grid_deg`` x ``grid_deg`` cells (NaN cells, no
    data, left out of each mean); the map itself when it is already that coarse or coarser."""
    n_lat, n_lon = albedo_map.shape
    f_lat = max(1, int(round(grid_deg / (180.0 / n_lat))))
    f_lon = max(1, int(round(grid_deg / (360.0 / n_lon))))
    if f_lat == 1 and f_lon == 1:
        return albedo_map
    if n_lat % f_lat or n_lon % f_lon:
        raise OnboardAlbedoError(f"onboard_grid_deg={grid_deg}: the {n_lat} x {n_lon} map does not "
                                 f"divide into {f_lat} x {f_lon} blocks; choose a divisor of its "
                                 "cell count")
    a = albedo_map.albedo.reshape(n_lat // f_lat, f_lat, n_lon // f_lon, f_lon)
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(a, axis=(1, 3)) if np.isnan(a).any() else a.mean(axis=(1, 3))
    lat = np.asarray(albedo_map.lat_edges_deg)[::f_lat]
    return AlbedoMap(mean, lat, albedo_map.lon0_deg, name=f"{albedo_map.name} at {grid_deg} deg",
                     source=albedo_map.source)


def onboard_map(model="lookup", grid_deg=2.0, albedo_constant=0.29, sky="clear", season=3,
                map_file=""):
    """The :class:`AlbedoMap` of an onboard model on its grid: ``lookup`` (the paper's Table 1
    zonal-seasonal values, Model 3), ``constant`` (``albedo_constant``, Model 4) or ``map`` (the
    file ``map_file``, coarsened)."""
    if model not in ONBOARD_MODELS:
        raise OnboardAlbedoError(f"onboard_albedo={model!r}: choose one of "
                                 f"{', '.join(ONBOARD_MODELS)}")
    if not (0.25 <= grid_deg <= 30.0):
        raise OnboardAlbedoError(f"onboard_grid_deg={grid_deg} must be in [0.25, 30] deg")
    n_lat, n_lon = int(round(180.0 / grid_deg)), int(round(360.0 / grid_deg))
    if model == "lookup":
        return AlbedoMap.lookup_table(sky, int(season), n_lat, n_lon)
    if model == "constant":
        return AlbedoMap.constant(albedo_constant, n_lat, n_lon)
    if not map_file:
        raise OnboardAlbedoError("onboard_albedo='map' needs onboard_map_file (a map other than "
                                 "the one the CSS are simulated with)")
    return coarsened(AlbedoMap.from_file(map_file), grid_deg)


class OnboardAlbedo:
    """The onboard model of the albedo currents of a constellation (see the module docstring).

    ``OnboardAlbedo(constellation, albedo_map, radius=R_EARTH_MEAN, edge_deg=12.0)``; call
    :meth:`currents` per step. ``edge_deg`` [deg]: the width of the smooth field-of-view edge
    (against the hard-edged integral on 1 deg cells, the wider the closer over 2-12 deg:
    docs/albedo-signal.md).
    """

    def __init__(self, constellation, albedo_map, radius=R_EARTH_MEAN, edge_deg=12.0):
        if not (0.0 < edge_deg < 30.0):
            raise OnboardAlbedoError(f"onboard_edge_deg={edge_deg} must be in (0, 30) deg")
        self.constellation = constellation
        self.map = albedo_map
        self.radius = float(radius)
        self.normals_E, self.weight = _equal_area_cells(albedo_map, radius)
        # the smooth step: f = x r(t), r rising from 0 to 1 over the angles fov +/- edge / 2
        fov = constellation.fov
        half = math.radians(edge_deg) / 2.0
        self.ramp_lo = np.cos(np.minimum(fov + half, math.pi / 2.0))   # r = 0 at and below
        self.ramp_hi = np.cos(np.maximum(fov - half, 0.0))             # r = 1 at and above
        self.normals_B = constellation.normals_B
        self.gain = constellation.i_max * constellation.scale            # [A] at 1 AU

    def cells(self, r_BN_N, r_SN_N, gmst):
        """(a (m,) [1], u_N (m, 3)) for the cells that are sunlit and
        seen from the spacecraft at ``r_BN_N`` [m] with the Sun at ``r_SN_N`` [m] (both from the
        Earth's centre, in N) and the sidereal angle ``gmst`` [rad]: their attitude-free weights
        a_c = alpha_c dA_c / pi cos(sun at the cell) cos(spacecraft at the cell) / d_c^2 (a
        fraction of the solar irradiance at the planet, per unit cosine at the photodiode) and
        unit directions from the spacecraft, in N."""
        E = dcm_EN(float(gmst))
        r = E @ np.asarray(r_BN_N, dtype=float)
        s = E @ np.asarray(r_SN_N, dtype=float)
        R = self.radius
        r2, s2 = float(r @ r), float(s @ s)
        proj = self.normals_E @ np.stack([r, s], axis=1)            # (M, 2): n . r, n . s
        pick = np.flatnonzero((proj[:, 0] > R) & (proj[:, 1] > R))
        if pick.size == 0:
            return np.zeros(0), np.zeros((0, 3))
        n = self.normals_E[pick]
        r_dot, s_dot = proj[pick, 0], proj[pick, 1]
        d2 = r2 - 2.0 * R * r_dot + R * R
        d = np.sqrt(d2)
        cos_sun = (s_dot - R) / np.sqrt(s2 - 2.0 * R * s_dot + R * R)
        cos_cell = (r_dot - R) / d
        a = self.weight[pick] * cos_sun * cos_cell / d2
        u_E = (R * n - r) / d[:, None]                              # spacecraft -> cell
        return a, u_E @ E                                           # rows: E^T u_E = u_N

    def currents(self, sigma_BN, r_BN_N, r_SN_N, gmst, jacobian=True):
        """(I_alb (k,) [A], W (k, 3) [A] or None) at the attitude ``sigma_BN``: the albedo current
        of each photodiode and w_i of the module docstring (in B), with which
        d I_alb,i / d sigma = n_i^T [w_i x] G (:func:`albedo_rows`)."""
        a, u_N = self.cells(r_BN_N, r_SN_N, gmst)
        k = len(self.gain)
        if a.size == 0:
            return np.zeros(k), (np.zeros((k, 3)) if jacobian else None)
        s = np.asarray(r_SN_N, dtype=float)
        g = self.gain * (AU * AU / float(s @ s))
        u_B = u_N @ mrp_to_dcm(sigma_BN).T                          # (m, 3)
        x = u_B @ self.normals_B.T                                  # (m, k) cosines off boresight
        lo, width = self.ramp_lo, self.ramp_hi - self.ramp_lo
        t = np.clip((x - lo) / width, 0.0, 1.0)
        step = t * t * (3.0 - 2.0 * t)
        I = g * (a @ (x * step))
        if not jacobian:
            return I, None
        slope = step + x * (6.0 * t * (1.0 - t) / width)            # f'(x) = r + x r'
        W = g[:, None] * ((slope * a[:, None]).T @ u_B)
        return I, W


def _equal_area_cells(albedo_map, radius):
    """(normals_E (M, 3), weight (M,) = alpha dA / pi [m^2]) of the map's grid
    with the longitudes of each latitude row merged in blocks of about 1 / cos(latitude) cells
    (a divisor of the row's cell count), so that the cells have about the same area everywhere:
    a lat-lon grid spends most of its cells near the poles, where they are small. A merged cell
    has the mean albedo of its cells (cells with no data, NaN, left out)."""
    a = albedo_map.albedo
    n_lat, n_lon = a.shape
    lat_edges = np.radians(albedo_map.lat_edges_deg)
    dlon = 2.0 * math.pi / n_lon
    divisors = [f for f in range(1, n_lon + 1) if n_lon % f == 0]
    normals, weight = [], []
    for i in range(n_lat):
        lat = 0.5 * (lat_edges[i] + lat_edges[i + 1])
        f = max(d for d in divisors if d <= max(1.0, 1.0 / max(math.cos(lat), 1e-9)))
        row = a[i].reshape(-1, f)
        data = np.isfinite(row)
        albedo = np.where(data, row, 0.0).sum(axis=1) / np.maximum(data.sum(axis=1), 1)
        lon = math.radians(albedo_map.lon0_deg) + (np.arange(n_lon // f) + 0.5) * f * dlon
        area = radius * radius * f * dlon * (math.sin(lat_edges[i + 1]) - math.sin(lat_edges[i]))
        normals.append(np.stack([math.cos(lat) * np.cos(lon), math.cos(lat) * np.sin(lon),
                                 np.full(lon.size, math.sin(lat))], axis=1))
        weight.append(albedo * area / math.pi)
    normals, weight = np.vstack(normals), np.concatenate(weight)
    keep = weight > 0.0                                 # cells with no albedo never contribute
    return np.ascontiguousarray(normals[keep]), weight[keep]


def albedo_rows(normals_B, W, G):
    """(k, 3) d I_alb / d sigma: row i = n_i^T [w_i x] G = (n_i x w_i)^T G for the normals
    ``normals_B`` (k, 3), ``W`` (k, 3) of :meth:`OnboardAlbedo.currents` and the MRP rotation gain
    ``G`` (3, 3)."""
    return np.cross(normals_B, W) @ np.asarray(G)
