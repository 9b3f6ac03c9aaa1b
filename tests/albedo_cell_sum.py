"""The albedo integral as its definition: every cell of the map, tested one by one.

Only the tests use it, as the reference the fast :class:`fmus.css_albedo.integral.AlbedoIntegrator`
must equal to 1e-12: no blocks, no selection, no cache; each cell's centre is tested for sunlight,
visibility and each instrument's field of view (paper Eq. 3-4, 6) and its term added.
"""

import math

import numpy as np


def cell_sum(albedo_map, r_sc_P, r_sun_P, nHat_P, fov, radius):
    """(k,) albedo ratio at each instrument, summed over every cell of ``albedo_map``.

    ``r_sc_P``, ``r_sun_P`` [m] (3,); ``nHat_P`` (k, 3) unit normals; ``fov`` [rad] scalar or (k,);
    ``radius`` [m].
    """
    R = float(radius)
    a = albedo_map.albedo
    n_lat, n_lon = a.shape
    lat_edges = np.radians(albedo_map.lat_edges_deg)
    lat = 0.5 * (lat_edges[1:] + lat_edges[:-1])
    dlon = 2.0 * math.pi / n_lon
    lon = math.radians(albedo_map.lon0_deg) + (np.arange(n_lon) + 0.5) * dlon
    lat_g, lon_g = np.meshgrid(lat, lon, indexing="ij")
    n = np.stack([np.cos(lat_g) * np.cos(lon_g), np.cos(lat_g) * np.sin(lon_g), np.sin(lat_g)],
                 axis=-1).reshape(-1, 3)
    area = (R * R * dlon * (np.sin(lat_edges[1:]) - np.sin(lat_edges[:-1])))[:, None] \
        * np.ones(n_lon)
    alpha = np.where(np.isfinite(a), a, 0.0).reshape(-1)
    r = np.asarray(r_sc_P, dtype=float)
    s = np.asarray(r_sun_P, dtype=float)
    normals = np.atleast_2d(np.asarray(nHat_P, dtype=float))
    cos_fov = np.cos(np.broadcast_to(np.asarray(fov, dtype=float), (len(normals),)))
    cell = R * n                                      # (N, 3) cell centres
    to_sc = r - cell
    to_sun = s - cell
    d = np.linalg.norm(to_sc, axis=1)
    cos_cell = np.einsum("ij,ij->i", to_sc, n) / d              # spacecraft above the cell
    cos_sun = np.einsum("ij,ij->i", to_sun, n) / np.linalg.norm(to_sun, axis=1)
    use = (cos_cell > 0.0) & (cos_sun > 0.0) & (alpha > 0.0)
    term = alpha * area.reshape(-1) / math.pi * cos_sun * cos_cell / d ** 2
    out = np.zeros(len(normals))
    u = -to_sc[use] / d[use, None]                     # from the spacecraft to the cell
    for i, (nk, cf) in enumerate(zip(normals, cos_fov)):
        cos_k = u @ nk
        seen = (cos_k > 0.0) & (cos_k >= cf)
        out[i] = np.sum(term[use][seen] * cos_k[seen])
    return out
