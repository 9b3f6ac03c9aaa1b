"""The albedo integral (paper Eq. 3-4, 6): irradiance reflected by a spherical planet onto instruments.

For instrument k with unit normal n_k and half field of view fov_k at the spacecraft position r,

    ratio_k = sum_A  alpha_A (s_A . n_A) (r_AI . n_A) (-r_AI . n_k) dA_A / (pi |r_AI|^2)

over the cells A whose centre is sunlit (s_A . n_A > 0, s_A the direction from the cell centre to
the sun), seen by the spacecraft (r_AI . n_A > 0, r_AI the unit vector from the cell to the
spacecraft) and inside the instrument's field of view (-r_AI . n_k >= cos fov_k, and > 0). The
ratio is the albedo irradiance at the instrument over the solar irradiance at the planet;
multiplied by the solar flux it is W/m^2. Cells with no data (NaN) contribute nothing.

How it is summed (:class:`AlbedoIntegrator`), every cell still tested or bounded exactly:

- Once per map and radius: the cells that carry albedo, in blocks of about ``block_deg`` x
  ``block_deg`` degrees, each block with its centre, its angular spread and the radius of a ball
  around its centre holding its cell centres; per cell its normal and alpha dA / pi.
- Per call, the candidate blocks: a superset of the blocks that can hold a cell both visible and
  sunlit, found for the directions to the spacecraft and the sun rounded to a grid (2 degrees or
  less) and kept, with its cells gathered in the order the call reads them, while they round to
  the same point (in low orbit for about 25 steps of 1 s). The superset depends on the call's
  inputs only, so every number of a call does, never the calls before (an FMU state restored
  replays bit for bit).
- Per cell of those blocks, the weight w_A = alpha dA/pi cos_sun cos_cell / d^4 (d the distance;
  0 where the cell is hidden or unlit): cell A adds w_A (R n_A - r) . n_k to instrument k. A
  block of weight 0 adds nothing; there is no other per-call test of the blocks.
- Per block and instrument, the block's cone seen from the spacecraft (its ball) against the field
  of view: wholly inside, the block adds its sum of w_A (n_A, 1), summed over the blocks inside
  each field in one product and then dotted with (R n_k, -r . n_k); wholly outside, nothing;
  only the blocks the edge of a field of view crosses are tested cell by cell.

The sum is the cell-by-cell sum's to about 1e-13 relative per instrument at 300 km and above
(rounding only: both subtract nearly equal distances; tests/test_albedo_integral.py checks 1e-12
against ``tests/albedo_cell_sum.py``). The data a call writes into are kept per thread between
calls; the maps and blocks are read-only.
"""

import math
import threading

import numpy as np

from ..common.constants import R_EARTH_MEAN
from ..common.errors import ConfigError

#: the grid the directions to the spacecraft and the sun (unit vectors, per component) and the
#: caps (in units of half of it, [rad]) are rounded to when the blocks to look at are found
CANDIDATE_STEP = 0.04
#: [m] a block is wholly inside or outside a field of view only by this much (the tests' rounding
#: errors are below 1e-7 m)
EDGE_MARGIN = 1e-3


class GeometryError(ConfigError):
    """Instrument normals, fields of view or positions that the integral cannot use."""


def check_instruments(nHat, fov):
    """Validated ``nHat`` (k, 3) unit normals and ``fov`` (k,) half angles [rad] in (0, pi]."""
    n = np.asarray(nHat, dtype=float)
    if n.ndim == 1:
        n = n[None, :]
    if n.ndim != 2 or n.shape[1] != 3:
        raise GeometryError(f"nHat must have shape (k, 3), got {np.shape(nHat)}")
    # |n| within 1e-6 of 1, checked on |n|^2 (NaN fails too); the message from the norms
    square = np.einsum("ij,ij->i", n, n)
    if n.shape[0] and not (square.min() >= (1.0 - 1e-6) ** 2 and square.max() <= (1.0 + 1e-6) ** 2):
        norms = np.linalg.norm(n, axis=1)
        bad = np.flatnonzero(~np.isfinite(norms) | (np.abs(norms - 1.0) > 1e-6))
        if bad.size:
            i = int(bad[0])
            raise GeometryError(f"instrument normal nHat[{i}] = {n[i].tolist()} has norm "
                                f"{norms[i]:.6g}; normals must be unit vectors (zero is not "
                                "allowed)")
    f = np.array(fov, dtype=float)                 # a copy
    if f.ndim == 0:
        f = np.full(n.shape[0], float(f))
    elif f.shape != (n.shape[0],):
        f = np.broadcast_to(f, (n.shape[0],)).copy()
    if n.shape[0] and not (f.min() > 0.0 and f.max() <= math.pi):
        bad = np.flatnonzero(~(f > 0.0) | ~(f <= math.pi))
        i = int(bad[0])
        raise GeometryError(f"fov[{i}] = {f[i]} rad is outside (0, pi]: the half field of view "
                            "must be positive and at most 180 deg")
    return n, f


class AlbedoIntegrator:
    """The albedo integral of one map on a sphere of radius ``radius`` [m], precomputed.

    ``block_deg`` [deg]: the size of the blocks of cells (see the module's text); 1 cell per block
    on maps as coarse as that. :meth:`ratio` is the integral.
    """

    def __init__(self, albedo_map, radius=R_EARTH_MEAN, block_deg=4.0):
        if not (radius > 0.0 and math.isfinite(radius)):
            raise GeometryError(f"radius={radius} m must be a positive number")
        self.radius = R = float(radius)
        a = albedo_map.albedo
        n_lat, n_lon = a.shape
        self.shape = (n_lat, n_lon)
        lat_edges = np.radians(albedo_map.lat_edges_deg)
        lat = 0.5 * (lat_edges[1:] + lat_edges[:-1])
        dlon = 2.0 * math.pi / n_lon
        lon = math.radians(albedo_map.lon0_deg) + (np.arange(n_lon) + 0.5) * dlon
        cos_lat = np.cos(lat)
        normals = np.stack([cos_lat[:, None] * np.cos(lon)[None, :],
                            cos_lat[:, None] * np.sin(lon)[None, :],
                            np.repeat(np.sin(lat)[:, None], n_lon, axis=1)], axis=-1)
        area = R * R * dlon * (np.sin(lat_edges[1:]) - np.sin(lat_edges[:-1]))
        weight = np.where(np.isfinite(a), a, 0.0) * area[:, None] / math.pi   # alpha dA / pi
        # blocks of rows x cols cells, row-major from the south; the cells of a block that carry
        # no albedo (and the padding past the grid's edge) become normal 0, weight 0, which is
        # never visible (r . 0 - R < 0); blocks without albedo are dropped
        rows = max(1, int(round(block_deg / math.degrees(np.median(np.diff(lat_edges))))))
        cols = max(1, int(round(block_deg / math.degrees(dlon))))
        n_br, n_bc = -(-n_lat // rows), -(-n_lon // cols)
        cells = n_lat * n_lon
        padded = np.full((n_br * rows, n_bc * cols), cells, dtype=np.int64)
        padded[:n_lat, :n_lon] = np.arange(cells).reshape(n_lat, n_lon)
        index = padded.reshape(n_br, rows, n_bc, cols).transpose(0, 2, 1, 3).reshape(
            n_br * n_bc, rows * cols)
        flat_weight = np.concatenate([weight.reshape(-1), [0.0]])
        real = (flat_weight > 0.0)[index]
        useful = real.any(axis=1)
        block_row = np.repeat(np.arange(n_br), n_bc)[useful]
        index, real = index[useful], real[useful]
        n_blocks, self.block_cells = len(index), rows * cols
        block_n = np.where(real[..., None], np.vstack([normals.reshape(-1, 3), np.zeros(3)])[index],
                           0.0)                                          # (blocks, cells, 3)
        # per cell, by block: n_x, n_y, n_z, 1, alpha dA / pi
        self.cell_data = np.ascontiguousarray(np.concatenate(
            [block_n.transpose(2, 0, 1), np.ones((1,) + real.shape),
             np.where(real, flat_weight[index], 0.0)[None]], axis=0))
        centre = block_n.sum(axis=1)
        centre /= np.linalg.norm(centre, axis=1)[:, None]
        chord = np.where(real, np.linalg.norm(block_n - centre[:, None, :], axis=2), 0.0).max(axis=1)
        spread = 2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0)) * (1.0 + 1e-9) + 1e-12   # [rad]
        ball = R * chord * (1.0 + 1e-9) + 1e-6        # [m] every cell centre within this of R c
        # per block the row (c, cos spread, sin spread, 1, ball^2, ball): one product per call
        # gives the visibility and sunlight tests and the block's cone (R c - r, |R c - r|^2 -
        # ball^2, ball)
        self.block_table = np.column_stack([centre, np.cos(spread), np.sin(spread),
                                            np.ones(n_blocks), ball * ball, ball])
        self.block_ball = ball
        # the latitude range of each row of blocks' cell centres, to look only at the rows a cap
        # can reach (widened by the largest spread: a block's centre may pass while its cells
        # lie up to twice its spread further out)
        first = np.arange(n_br) * rows
        self._row_lo = lat[first].tolist()
        self._row_hi = lat[np.minimum(first + rows, n_lat) - 1].tolist()
        self._row_start = np.searchsorted(block_row, np.arange(n_br + 1)).tolist()
        self._spread_max = float(spread.max())
        self._local = threading.local()

    def _candidates(self, r_hat, cap_r, s_hat, cap_s):
        """The candidate blocks, a superset of those holding a cell both seen and lit, or None:
        (per block (c, 1, ball^2, ball), (blocks, 6); per cell by block (8, blocks, cells) with
        rows n, 1 filled and 4-7 for the call; alpha dA / pi (cells,); the largest ball [m]).

        The superset is a function of the directions and caps rounded to a grid
        (CANDIDATE_STEP), found for the rounded values with caps widened to cover every
        direction and cap that rounds to them, and kept (per thread) while they stay the same:
        every number a call computes depends on its inputs only."""
        h, hc = CANDIDATE_STEP, CANDIDATE_STEP / 2.0
        key = (round(r_hat[0] / h), round(r_hat[1] / h), round(r_hat[2] / h), math.ceil(cap_r / hc),
               round(s_hat[0] / h), round(s_hat[1] / h), round(s_hat[2] / h), math.ceil(cap_s / hc))
        local = self._local
        found = getattr(local, "candidates", None)
        if found is not None and found[0] == key:
            return found[1]
        # a unit vector within h sqrt(3)/2 of the grid point q is within this angle of q / |q|
        off = 0.5 * math.sqrt(3.0) * h
        spread = math.asin(min(1.0, off / (1.0 - off))) + 1e-9
        axes = []
        for grid, cap_step in ((key[0:3], key[3]), (key[4:7], key[7])):
            q = [g * h for g in grid]
            norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
            axes.append(([v / norm for v in q], min(math.pi, cap_step * hc + spread)))
        (qr, wide_r), (qs, wide_s) = axes
        lat_r = math.asin(max(-1.0, min(1.0, qr[2])))
        reach = wide_r + 2.0 * self._spread_max + 1e-9
        lo_row, hi_row = 0, len(self._row_lo)
        while lo_row < hi_row and self._row_hi[lo_row] < lat_r - reach:
            lo_row += 1
        while hi_row > lo_row and self._row_lo[hi_row - 1] > lat_r + reach:
            hi_row -= 1
        lo, hi = self._row_start[lo_row], self._row_start[hi_row]
        coef = np.array([[qr[0], qs[0]], [qr[1], qs[1]], [qr[2], qs[2]],
                         [-math.cos(wide_r), -math.cos(wide_s)],
                         [math.sin(wide_r), math.sin(wide_s)], [0.0, 0.0], [0.0, 0.0],
                         [0.0, 0.0]])
        test = self.block_table[lo:hi] @ coef
        blocks = np.flatnonzero(np.minimum(test[:, 0], test[:, 1]) >= -1e-12) + lo
        found = None
        if blocks.size:
            # per cell by block: n (3), 1, then per call (see _weigh_cells) w, d, d^4 e, e
            static = self.cell_data.take(blocks, axis=1)            # (5, blocks, cells)
            cells = np.empty((8,) + static.shape[1:])
            cells[:4] = static[:4]
            found = (self.block_table[blocks][:, [0, 1, 2, 5, 6, 7]], cells,
                     static[4].reshape(-1), float(self.block_ball[blocks].max()))
        local.candidates = (key, found)
        return found

    def _fields(self, cos_fov, k):
        """Per field of view, kept (per thread) while ``cos_fov`` is unchanged (phi =
        min(fov, 90 deg)): the columns (-cos phi, n_k, -+sin phi) of the cone tests and the rows
        ([R n_k, -r . n_k], cos phi) of the sums, both for the caller to fill with n_k; the least
        sin phi and sin phi."""
        key = cos_fov.tobytes()
        fields = getattr(self._local, "fields", None)
        if fields is None or fields[0] != key:
            c = np.maximum(cos_fov, 0.0)
            s = np.sqrt(1.0 - c * c)
            columns = np.zeros((5, 2 * k))
            columns[0] = -np.concatenate([c, c])
            columns[4] = np.concatenate([-s, s])
            to_k = np.zeros((5, k))
            to_k[4] = c
            fields = self._local.fields = (key, columns, columns.reshape(5, 2, k)[1:4], to_k,
                                           float(s.min()), s)
        return fields[1:]

    def ratio(self, r_sc_P, r_sun_P, nHat_P, cos_fov):
        """(k,) albedo ratio at the instruments; fast path with validated inputs.

        ``r_sc_P``, ``r_sun_P``: [m] (3,) planet-fixed positions; ``nHat_P``: (k, 3) unit normals;
        ``cos_fov``: (k,) cosine of each half field of view.
        """
        R = self.radius
        rx, ry, rz = np.asarray(r_sc_P, dtype=float).tolist()
        sx, sy, sz = np.asarray(r_sun_P, dtype=float).tolist()
        r2, s2 = rx * rx + ry * ry + rz * rz, sx * sx + sy * sy + sz * sz
        if not (r2 > R * R):
            raise GeometryError(f"spacecraft at |r| = {math.sqrt(r2):.1f} m is inside the planet "
                                f"(radius {R:.1f} m)")
        if not s2 > 0.0:
            raise GeometryError("r_sun_P is the planet's centre: the sun must be elsewhere")
        rn, sn = math.sqrt(r2), math.sqrt(s2)
        k = nHat_P.shape[0]
        # the candidate blocks: every cell that is both seen ({n . r_hat > R/|r|}) and lit
        # ({n . s_hat > R/|s|}) lies in one
        found = self._candidates((rx / rn, ry / rn, rz / rn), math.acos(R / rn),
                                 (sx / sn, sy / sn, sz / sn), math.acos(min(1.0, R / sn)))
        if found is None or k == 0:
            return np.zeros(k)
        table, cells, weight, ball_max = found
        # the per-call coefficients in one array: the cells' (4 x 4), the blocks' cones (6 x 5)
        # and the instruments' rows [R n_k, -r . n_k] (4 x 3)
        m2R, RR = -2.0 * R, R * R
        coef = np.array([rx, ry, rz, -R, m2R * rx, m2R * ry, m2R * rz, r2 + RR,
                         sx, sy, sz, -R, m2R * sx, m2R * sy, m2R * sz, s2 + RR,
                         m2R * rx, R, 0.0, 0.0, 0.0, m2R * ry, 0.0, R, 0.0, 0.0,
                         m2R * rz, 0.0, 0.0, R, 0.0, RR + r2, -rx, -ry, -rz, 0.0,
                         -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                         R, 0.0, 0.0, 0.0, R, 0.0, 0.0, 0.0, R, -rx, -ry, -rz])
        sums = self._weigh_cells(cells, weight, coef[:16].reshape(4, 4))
        # per block its cone seen from the spacecraft: D cos beta = sqrt(|R c - r|^2 - ball^2),
        # R c - r, D sin beta = ball
        cone = np.dot(table, coef[16:46].reshape(6, 5))
        near = cone[:, 0]
        np.maximum(near, 0.0, out=near)
        np.sqrt(near, out=near)
        cos_fov = cos_fov if type(cos_fov) is np.ndarray else np.asarray(cos_fov, dtype=float)
        columns, normals, to_k, sin_min, sin_phi = self._fields(cos_fov, k)
        normals[...] = nHat_P.T[:, None, :]
        inside, crossed = self._against_fields(np.dot(cone, columns), cone, sin_phi,
                                               ball_max * (1.0 + 1e-9) < (rn - R) * sin_min)
        crossed &= sums[:, 3:4] > 0.0                 # a block of weight 0 adds nothing
        # (R n - r) . n_k = [n, 1] . [R n_k, -r . n_k]
        np.dot(coef[46:].reshape(4, 3), nHat_P.T, out=to_k[:4])
        out = np.einsum("kj,jk->k", np.dot(inside.T, sums), to_k[:4])
        pairs = np.flatnonzero(crossed)
        if pairs.size:
            block, k_of = np.divmod(pairs, k)
            pick = cells[:6].take(block, axis=1)      # (6, pairs, cells): n, 1, w, d
            at = to_k.take(k_of, axis=1)              # (5, pairs)
            dots = np.einsum("jqp,jq->qp", pick[:4], at[:4])
            limit = pick[5]
            limit *= at[4][:, None]
            out += np.bincount(k_of, np.einsum("qp,qp,qp->q", dots, pick[4], dots >= limit),
                               minlength=k)
        return out

    @staticmethod
    def _weigh_cells(cells, weight, coef):
        """Write each candidate cell's weight w (alpha dA/pi cos_sun cos_cell / d^4: the cell
        adds w (R n - r) . n_k to instrument k; 0 where hidden or unlit) and distance d [m] into
        ``cells`` rows 4 and 5 (6 and 7 scratch); return (blocks, 4) per block the sums of w n and
        of w. ``coef`` (4, 4): rows [r, -R], [-2R r, |r|^2 + R^2] and the same for the sun."""
        flat = cells.reshape(8, -1)
        # per cell: a = r . n - R, d^2, b = s . n - R (the cosines times distances), |s - R n|^2
        np.dot(coef, flat[:4], out=flat[4:])
        a_b = flat[4::2]
        np.maximum(a_b, 0.0, out=a_b)                 # hidden or unlit: weight 0
        w, d, e = flat[4], flat[5], flat[7]
        w *= weight
        w *= flat[6]
        np.multiply(d, d, out=flat[6])
        d_e = flat[5::2]
        np.sqrt(d_e, out=d_e)
        flat[6] *= e
        w /= flat[6]
        return np.einsum("jbp,bp->bj", cells[:4], cells[4])

    @staticmethod
    def _against_fields(edge, cone, sin_phi, narrow_cones):
        """(blocks, k) booleans: the block lies wholly inside field k, the edge of field k
        crosses it. ``edge`` (blocks, 2 k): D (cos theta - cos(phi - beta)) and
        D (cos theta - cos(phi + beta)), theta the angle from the instrument's normal to the
        block's centre, beta the block's angular radius; ``cone``: (blocks, 5) D cos beta,
        R c - r, D sin beta [m]; ``narrow_cones``: every block's cone (beta) is known to be
        narrower than every field (phi), and none holds the spacecraft."""
        k = edge.shape[1] // 2
        inside = edge[:, :k] > EDGE_MARGIN
        crossed = edge[:, k:] >= -EDGE_MARGIN
        if not narrow_cones:
            # beta >= phi: never wholly inside; the spacecraft in the ball: any direction
            sin_beta = cone[:, 4] / np.sqrt(np.maximum(cone[:, 0] ** 2 + cone[:, 4] ** 2, 1e-300))
            inside &= ~np.greater_equal.outer(sin_beta, sin_phi)
            crossed[sin_beta >= 1.0] = True
        crossed ^= inside
        return inside, crossed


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
    if r.shape != (3,) or s.shape != (3,) or not all(map(math.isfinite, r.tolist() + s.tolist())):
        raise GeometryError(f"r_sc_P and r_sun_P must be finite 3-vectors, got {r} and {s}")
    return albedo_map.integrator(radius).ratio(r, s, n, np.cos(f))
