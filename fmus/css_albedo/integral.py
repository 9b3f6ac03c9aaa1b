"""The albedo integral (paper Eq. 3-4, 6): irradiance reflected by a spherical planet onto instruments.

For instrument k with unit normal n_k and half field of view fov_k at the spacecraft position r,

    ratio_k = sum_A  alpha_A (s_A . n_A) (r_AI . n_A) (-r_AI . n_k) dA_A / (pi |r_AI|^2)

over the cells A whose centre is sunlit (s_A . n_A > 0, s_A the direction from the cell centre to
the sun), seen by the spacecraft (r_AI . n_A > 0, r_AI the unit vector from the cell to the
spacecraft) and inside the instrument's field of view (-r_AI . n_k >= cos fov_k, and > 0). The
ratio is the albedo irradiance at the instrument over the solar irradiance at the planet;
multiplied by the solar flux it is W/m^2. Cells with no data (NaN) contribute nothing.

Speed: everything that depends only on the map and the radius (cell normals, areas,
albedo * area / pi) is computed once per map and radius (:class:`AlbedoIntegrator`). Per call,
only the rows of the grid that cut the visible cap are visited, and in each row only the columns
the cap can reach; the instruments then share one matrix product over the cells that are both
sunlit and visible.
"""

import math

import numpy as np

from ..common.constants import R_EARTH_MEAN
from ..common.errors import ConfigError


class GeometryError(ConfigError):
    """Instrument normals, fields of view or positions that the integral cannot use."""


def check_instruments(nHat, fov):
    """Validated ``nHat`` (k, 3) unit normals and ``fov`` (k,) half angles [rad] in (0, pi]."""
    n = np.asarray(nHat, dtype=float)
    if n.ndim == 1:
        n = n[None, :]
    if n.ndim != 2 or n.shape[1] != 3:
        raise GeometryError(f"nHat must have shape (k, 3), got {np.shape(nHat)}")
    norms = np.linalg.norm(n, axis=1)
    bad = np.flatnonzero(~np.isfinite(norms) | (np.abs(norms - 1.0) > 1e-6))
    if bad.size:
        i = int(bad[0])
        raise GeometryError(f"instrument normal nHat[{i}] = {n[i].tolist()} has norm {norms[i]:.6g}; "
                            "normals must be unit vectors (zero is not allowed)")
    f = np.broadcast_to(np.asarray(fov, dtype=float), (n.shape[0],)).copy()
    bad = np.flatnonzero(~(f > 0.0) | ~(f <= math.pi))
    if bad.size:
        i = int(bad[0])
        raise GeometryError(f"fov[{i}] = {f[i]} rad is outside (0, pi]: the half field of view "
                            "must be positive and at most 180 deg")
    return n, f


class AlbedoIntegrator:
    """The albedo integral of one map on a sphere of radius ``radius`` [m], precomputed.

    The grid is cut into blocks of about ``block_deg`` x ``block_deg`` degrees. Per call a block is
    visited only if some cell centre in it may be both visible and sunlit (its centre within the
    visible cap and the sunlit cap, each widened by the block's own angular radius).
    """

    def __init__(self, albedo_map, radius=R_EARTH_MEAN, block_deg=5.0):
        if not (radius > 0.0 and math.isfinite(radius)):
            raise GeometryError(f"radius={radius} m must be a positive number")
        self.radius = float(radius)
        a = albedo_map.albedo
        n_lat, n_lon = a.shape
        lat_edges = np.radians(albedo_map.lat_edges_deg)
        lat = 0.5 * (lat_edges[1:] + lat_edges[:-1])
        dlon = 2.0 * math.pi / n_lon
        lon = math.radians(albedo_map.lon0_deg) + (np.arange(n_lon) + 0.5) * dlon
        cos_lat = np.cos(lat)
        normals = np.stack([cos_lat[:, None] * np.cos(lon)[None, :],
                            cos_lat[:, None] * np.sin(lon)[None, :],
                            np.repeat(np.sin(lat)[:, None], n_lon, axis=1)], axis=-1)
        area = radius * radius * dlon * (np.sin(lat_edges[1:]) - np.sin(lat_edges[:-1]))
        weight = np.where(np.isfinite(a), a, 0.0) * area[:, None] / math.pi   # alpha dA / pi
        # blocks of rows x cols cells; a block that overhangs the grid is padded with a dummy cell
        # (normal 0, weight 0) that never passes the visibility test
        rows = max(1, int(round(block_deg / math.degrees(np.median(np.diff(lat_edges))))))
        cols = max(1, int(round(block_deg / math.degrees(dlon))))
        n_br, n_bc = -(-n_lat // rows), -(-n_lon // cols)
        index = np.full((n_br, rows, n_bc, cols), n_lat * n_lon, dtype=np.int64)
        cell = np.arange(n_lat * n_lon).reshape(n_lat, n_lon)
        padded = np.full((n_br * rows, n_bc * cols), n_lat * n_lon, dtype=np.int64)
        padded[:n_lat, :n_lon] = cell
        index = padded.reshape(n_br, rows, n_bc, cols).transpose(0, 2, 1, 3).reshape(
            n_br * n_bc, rows * cols)
        flat_normals = np.vstack([normals.reshape(-1, 3), np.zeros((1, 3))])
        flat_weight = np.concatenate([weight.reshape(-1), [0.0]])
        # per cell the row (n_x, n_y, n_z, 1, 0): the last column receives the distance per call
        rows5 = np.zeros((flat_normals.shape[0], 5))
        rows5[:, :3] = flat_normals
        rows5[:, 3] = 1.0
        self.block_rows = rows5[index]                      # (blocks, cells, 5)
        self.block_weight = flat_weight[index]              # (blocks, cells)
        self.block_normals = self.block_rows[..., :3]
        centre = self.block_normals.sum(axis=1)
        centre /= np.linalg.norm(centre, axis=1)[:, None]
        real = index < n_lat * n_lon
        cos_spread = np.where(real, np.einsum("bcj,bj->bc", self.block_normals, centre), 1.0)
        spread = np.arccos(np.clip(cos_spread.min(axis=1), -1.0, 1.0)) + 1e-9
        self.block_centre = centre
        self.cos_spread, self.sin_spread = np.cos(spread), np.sin(spread)
        self.shape = (n_lat, n_lon)

    def ratio(self, r_sc_P, r_sun_P, nHat_P, cos_fov):
        """(k,) albedo ratio at the instruments; fast path with validated inputs.

        ``r_sc_P``, ``r_sun_P``: [m] (3,) planet-fixed positions; ``nHat_P``: (k, 3) unit normals;
        ``cos_fov``: (k,) cosine of each half field of view.
        """
        r = np.asarray(r_sc_P, dtype=float)
        s = np.asarray(r_sun_P, dtype=float)
        R = self.radius
        r2 = float(r @ r)
        if not (r2 > R * R):
            raise GeometryError(f"spacecraft at |r| = {math.sqrt(r2):.1f} m is inside the planet "
                                f"(radius {R:.1f} m)")
        s2 = float(s @ s)
        rn, sn = math.sqrt(r2), math.sqrt(s2)
        k = nHat_P.shape[0]
        # blocks that may hold a cell centre inside both caps {n . r_hat > R/|r|}, {n . s_hat > R/|s|}
        cos_r, cos_s = R / rn, min(1.0, R / sn)
        sin_r, sin_s = math.sqrt(1.0 - cos_r * cos_r), math.sqrt(1.0 - cos_s * cos_s)
        centre = self.block_centre
        cs, ss = self.cos_spread, self.sin_spread
        # centre . axis >= cos(cap + spread) = cos cap cos spread - sin cap sin spread
        keep = ((centre @ r) >= rn * (cos_r * cs - sin_r * ss)) & \
            ((centre @ s) >= sn * (cos_s * cs - sin_s * ss))
        keep = np.flatnonzero(keep)
        if keep.size == 0:
            return np.zeros(k)
        rows = self.block_rows[keep].reshape(-1, 5)      # (m, 5): n, 1, (distance)
        w = self.block_weight[keep].reshape(-1)
        pick = np.zeros((5, 2))
        pick[:3, 0], pick[:3, 1] = r, s
        proj = rows @ pick                               # (m, 2): r . n, s . n
        r_dot, s_dot = proj[:, 0], proj[:, 1]
        # unlit or hidden cells keep a zero weight rather than being removed: a boolean gather of
        # the rows costs more than carrying the few extra ones
        lit = (r_dot > R) & (s_dot > R)
        if not lit.any():
            return np.zeros(k)
        d2 = r2 - 2.0 * R * r_dot + R * R                # |r - R n|^2
        d = np.sqrt(d2)
        cos_sun = (s_dot - R) / np.sqrt(s2 - 2.0 * R * s_dot + R * R)
        # alpha dA/pi * cos_sun * cos_cell / d^2 * (1/d, which turns the projection below into cos)
        w = np.where(lit, w * cos_sun * (r_dot - R) / (d2 * d2), 0.0)
        # (R n - r) . n_k = d cos(angle from boresight k); inside the FOV when >= d max(cos fov, 0)
        rows[:, 4] = d
        coef = np.empty((5, k))
        coef[:3] = R * nHat_P.T
        coef[3] = -(nHat_P @ r)
        coef[4] = -np.maximum(cos_fov, 0.0)
        inside = (rows @ coef >= 0.0).astype(float)      # (m, k)
        # sum_A w_A inside_Ak (R n_A - r) . n_k = n_k . (R sum w inside n) + coef3_k sum w inside
        sums = inside.T @ (rows * w[:, None])            # (k, 5); columns 0-3 are used
        return R * (sums[:, :3] * nHat_P).sum(axis=1) + sums[:, 3] * coef[3]


def albedo_ratio(albedo_map, r_sc_P, r_sun_P, nHat_P, fov, radius=R_EARTH_MEAN):
    """(k,) albedo irradiance at each instrument over the solar irradiance at the planet.

    ``albedo_map``: :class:`~fmus.css_albedo.maps.AlbedoMap`; ``r_sc_P``, ``r_sun_P``: [m] (3,)
    spacecraft and sun positions from the planet's centre in the planet-fixed frame; ``nHat_P``:
    (k, 3) unit instrument normals in the same frame; ``fov``: [rad] half field of view, scalar or
    (k,), in (0, pi]; ``radius``: [m] planet radius (default the mean Earth radius).
    The map's precomputation is cached per radius, so repeated calls cost only the sum.
    """
    n, f = check_instruments(nHat_P, fov)
    r = np.asarray(r_sc_P, dtype=float)
    s = np.asarray(r_sun_P, dtype=float)
    if r.shape != (3,) or s.shape != (3,) or not (np.all(np.isfinite(r)) and np.all(np.isfinite(s))):
        raise GeometryError(f"r_sc_P and r_sun_P must be finite 3-vectors, got {r} and {s}")
    return albedo_map.integrator(radius).ratio(r, s, n, np.cos(f))
