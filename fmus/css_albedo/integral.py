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
- Per call, the blocks that can hold a cell both visible and sunlit. A superset is found for the
  directions to the spacecraft and the sun rounded to a grid (2 degrees or less) and kept while
  they round to the same point (in low orbit for about 25 steps of 1 s); the exact test then
  runs over that superset only. The superset depends on the call's inputs only, so every
  number of a call does, never the calls before (an FMU state restored replays bit for bit).
- Per cell of those blocks, the weight w_A = alpha dA/pi cos_sun cos_cell / d^4 (d the distance):
  cell A adds w_A (R n_A - r) . n_k to instrument k.
- Per block and instrument, the block's cone seen from the spacecraft (its ball) against the field
  of view: wholly inside, the block adds n_k . sum_A w_A (R n_A - r), one product for all
  instruments; wholly outside, nothing; only the blocks the edge of a field of view crosses are
  tested cell by cell.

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
    f = np.asarray(fov, dtype=float)
    f = np.full(n.shape[0], float(f)) if f.ndim == 0 else np.broadcast_to(f, (n.shape[0],)).copy()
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
        """(table columns, block numbers) of a superset of the blocks :meth:`ratio` keeps.

        The superset is a function of the directions and caps rounded to a grid
        (CANDIDATE_STEP), found for the rounded values with caps widened to cover every
        direction and cap that rounds to them, and kept while they stay the same: the blocks a
        call keeps, and every number it computes, depend on its inputs only."""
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
        data = (np.ascontiguousarray(self.block_table[blocks].T), blocks)
        local.candidates = (key, data)
        local.kept = None
        return data

    def _kept(self, keep, blocks):
        """The kept blocks' cells, gathered once per set of blocks: (cells: n, 1, w, d by block;
        alpha dA / pi; the per-call buffer; the largest ball [m])."""
        key = keep.tobytes()
        kept = getattr(self._local, "kept", None)
        if kept is None or kept[0] != key:
            chosen = blocks[keep]
            static = self.cell_data.take(chosen, axis=1)
            cells = np.empty((6,) + static.shape[1:])
            cells[:4] = static[:4]
            kept = self._local.kept = (key, cells, static[4].reshape(-1),
                                       np.empty((4, static[0].size)),
                                       float(self.block_ball[chosen].max()))
        return kept[1:]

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
            fields = self._local.fields = (key, columns, to_k, float(s.min()), s)
        return fields[1:]

    def ratio(self, r_sc_P, r_sun_P, nHat_P, cos_fov):
        """(k,) albedo ratio at the instruments; fast path with validated inputs.

        ``r_sc_P``, ``r_sun_P``: [m] (3,) planet-fixed positions; ``nHat_P``: (k, 3) unit normals;
        ``cos_fov``: (k,) cosine of each half field of view.
        """
        R = self.radius
        r = np.asarray(r_sc_P, dtype=float)
        rx, ry, rz = r.tolist()
        sx, sy, sz = np.asarray(r_sun_P, dtype=float).tolist()
        r2, s2 = rx * rx + ry * ry + rz * rz, sx * sx + sy * sy + sz * sz
        if not (r2 > R * R):
            raise GeometryError(f"spacecraft at |r| = {math.sqrt(r2):.1f} m is inside the planet "
                                f"(radius {R:.1f} m)")
        if not s2 > 0.0:
            raise GeometryError("r_sun_P is the planet's centre: the sun must be elsewhere")
        rn, sn = math.sqrt(r2), math.sqrt(s2)
        k = nHat_P.shape[0]
        # the caps {n . r_hat > R/|r|} (seen) and {n . s_hat > R/|s|} (lit)
        cos_r, cos_s = R / rn, min(1.0, R / sn)
        sin_r, sin_s = math.sqrt(1.0 - cos_r * cos_r), math.sqrt(1.0 - cos_s * cos_s)
        table, blocks = self._candidates((rx / rn, ry / rn, rz / rn), math.acos(cos_r),
                                         (sx / sn, sy / sn, sz / sn), math.acos(cos_s))
        # a block may hold a cell in a cap when centre . axis >= cos(cap + spread); then its cone
        # seen from the spacecraft: |R c - r|^2 - ball^2 (D^2 cos^2 beta), R c - r, ball
        m2R = -2.0 * R
        test = np.array([[rx, ry, rz, -rn * cos_r, rn * sin_r, 0.0, 0.0, 0.0],
                         [sx, sy, sz, -sn * cos_s, sn * sin_s, 0.0, 0.0, 0.0],
                         [m2R * rx, m2R * ry, m2R * rz, 0.0, 0.0, R * R + r2, -1.0, 0.0],
                         [R, 0.0, 0.0, 0.0, 0.0, -rx, 0.0, 0.0],
                         [0.0, R, 0.0, 0.0, 0.0, -ry, 0.0, 0.0],
                         [0.0, 0.0, R, 0.0, 0.0, -rz, 0.0, 0.0],
                         [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]) @ table
        keep = np.flatnonzero(np.minimum(test[0], test[1]) >= 0.0)
        if keep.size == 0 or k == 0:
            return np.zeros(k)
        cells, weight, q, ball_max = self._kept(keep, blocks)
        sums = self._weigh_cells(cells, weight, q, (rx, ry, rz, r2), (sx, sy, sz, s2))
        cone = test[2:].take(keep, axis=1)            # (5, blocks): D^2 cos^2 beta, R c - r, ball
        np.maximum(cone[0], 0.0, out=cone[0])
        np.sqrt(cone[0], out=cone[0])
        cos_fov = cos_fov if type(cos_fov) is np.ndarray else np.asarray(cos_fov, dtype=float)
        columns, to_k, sin_min, sin_phi = self._fields(cos_fov, k)
        inside, crossed = self._against_fields(cone, nHat_P, columns, sin_phi,
                                               ball_max * (1.0 + 1e-9) < (rn - R) * sin_min)
        # (R n - r) . n_k = [n, 1] . [R n_k, -r . n_k]
        np.matmul(np.array([[R, 0.0, 0.0], [0.0, R, 0.0], [0.0, 0.0, R], [-rx, -ry, -rz]]),
                  nHat_P.T, out=to_k[:4])
        out = np.einsum("bk,bk->k", sums @ to_k[:4], inside)
        pairs = np.flatnonzero(crossed)
        if pairs.size:
            block, k_of = np.divmod(pairs, k)
            pick = cells.take(block, axis=1)          # (6, pairs, cells)
            at = to_k.take(k_of, axis=1)              # (5, pairs)
            dots = np.einsum("jqp,jq->qp", pick[:4], at[:4])
            limit = pick[5]
            limit *= at[4][:, None]
            out += np.bincount(k_of, np.einsum("qp,qp,qp->q", dots, pick[4], dots >= limit),
                               minlength=k)
        return out

    def _weigh_cells(self, cells, weight, q, r, s):
        """Write each kept cell's weight w (alpha dA/pi cos_sun cos_cell / d^4: the cell adds
        w (R n - r) . n_k to instrument k) and distance d [m] into ``cells`` rows 4 and 5; return
        (blocks, 4) per block the sums of w n and of w. ``r``, ``s``: (x, y, z, |.|^2) [m]."""
        R, m2R = self.radius, -2.0 * self.radius
        flat = cells.reshape(6, -1)
        # per cell: a = r . n - R, b = s . n - R (the cosines times distances), d^2, |s - R n|^2
        np.matmul(np.array([[r[0], r[1], r[2], -R], [s[0], s[1], s[2], -R],
                            [m2R * r[0], m2R * r[1], m2R * r[2], r[3] + R * R],
                            [m2R * s[0], m2R * s[1], m2R * s[2], s[3] + R * R]]), flat[:4], out=q)
        np.maximum(q[:2], 0.0, out=q[:2])            # hidden or unlit: weight 0
        np.sqrt(q[2:], out=q[2:])
        w, d = flat[4], q[2]
        np.multiply(q[0], weight, out=w)
        w *= q[1]
        flat[5] = d
        np.multiply(d, d, out=q[0])
        q[0] *= q[0]
        q[0] *= q[3]
        w /= q[0]
        return np.einsum("jbp,bp->bj", cells[:4], cells[4])

    @staticmethod
    def _against_fields(cone, nHat_P, columns, sin_phi, narrow_cones):
        """(blocks, k) booleans: the block lies wholly inside field k, the edge of field k
        crosses it. ``cone``: (5, blocks) D cos beta, R c - r, D sin beta [m]; ``columns``: this
        thread's from :meth:`_fields`; ``narrow_cones``: every block's cone (beta) is known to be
        narrower than every field (phi), and none holds the spacecraft."""
        k = nHat_P.shape[0]
        columns[1:4, :k] = nHat_P.T
        columns[1:4, k:] = columns[1:4, :k]
        # D (cos theta - cos(phi - beta)) and D (cos theta - cos(phi + beta)), theta the angle
        # from the instrument's normal to the block's centre, beta the block's angular radius
        edge = cone.T @ columns
        inside = edge[:, :k] > EDGE_MARGIN
        crossed = edge[:, k:] >= -EDGE_MARGIN
        if not narrow_cones:
            # beta >= phi: never wholly inside; the spacecraft in the ball: any direction
            sin_beta = cone[4] / np.sqrt(np.maximum(cone[0] ** 2 + cone[4] ** 2, 1e-300))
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
