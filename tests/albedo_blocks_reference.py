"""The blocked albedo sum as main computed it before issue 24's fourth pass, for the tests only.

The reference the fast :meth:`fmus.css_albedo.integral.AlbedoIntegrator.ratio` must equal to
1e-12: the same blocks of cells (the integrator's set-up tables), but no candidate superset and no
cache: every block is tested per call for a cell both seen and lit, the kept blocks' cells are
weighed, and each block's sum is dotted with each instrument's row on its own before the blocks
are summed (the fast path sums the blocks inside a field first).
"""

import math

import numpy as np

EDGE_MARGIN = 1e-3          # [m], as in fmus.css_albedo.integral


def blocks_ratio(integrator, r_sc_P, r_sun_P, nHat_P, cos_fov):
    """(k,) albedo ratio of ``integrator``'s map, summed block by block without caches.

    ``r_sc_P``, ``r_sun_P`` [m] (3,); ``nHat_P`` (k, 3) unit normals; ``cos_fov`` (k,).
    """
    R = integrator.radius
    r = np.asarray(r_sc_P, dtype=float)
    s = np.asarray(r_sun_P, dtype=float)
    nHat_P = np.asarray(nHat_P, dtype=float)
    rn, sn = math.sqrt(r @ r), math.sqrt(s @ s)
    k = len(nHat_P)
    cos_r, cos_s = R / rn, min(1.0, R / sn)
    sin_r, sin_s = math.sqrt(1.0 - cos_r ** 2), math.sqrt(1.0 - cos_s ** 2)
    table = integrator.block_table.T    # (8, blocks): c, cos, sin spread, 1, ball^2, ball
    # a block may hold a cell in a cap when centre . axis >= cos(cap + spread)
    seen = table[:3].T @ r - rn * cos_r * table[3] + rn * sin_r * table[4]
    lit = table[:3].T @ s - sn * cos_s * table[3] + sn * sin_s * table[4]
    keep = np.flatnonzero(np.minimum(seen, lit) >= 0.0)
    if keep.size == 0 or k == 0:
        return np.zeros(k)
    cells = integrator.cell_data.take(keep, axis=1)              # (5, blocks, cells)
    # per cell, from [n, 1] in one product as main took it (near the terminator b = s . n - R
    # cancels: another order of the sums rounds it otherwise): a = r . n - R, b = s . n - R,
    # d^2 = |r - R n|^2, |s - R n|^2
    q = np.array([[*r, -R], [*s, -R], [*(-2.0 * R * r), r @ r + R * R],
                  [*(-2.0 * R * s), s @ s + R * R]]) @ cells[:4].reshape(4, -1)
    a, b = np.maximum(q[:2], 0.0).reshape(2, *cells.shape[1:])
    d, e = np.sqrt(q[2:]).reshape(2, *cells.shape[1:])
    w = a * cells[4] * b / ((d * d) * (d * d) * e)
    sums = np.einsum("jbp,bp->bj", cells[:4], w)                # (blocks, 4): sum w n, sum w
    # each block's cone seen from the spacecraft: D cos beta, R c - r, D sin beta (its ball)
    c, ball = table[:3, keep].T, table[7, keep]
    offset = R * c - r
    near = np.sqrt(np.maximum(np.einsum("bi,bi->b", offset, offset) - ball ** 2, 0.0))
    phi_cos = np.maximum(cos_fov, 0.0)
    phi_sin = np.sqrt(1.0 - phi_cos ** 2)
    toward = offset @ nHat_P.T                                   # D cos theta
    inside = toward - np.outer(near, phi_cos) - np.outer(ball, phi_sin) > EDGE_MARGIN
    crossed = toward - np.outer(near, phi_cos) + np.outer(ball, phi_sin) >= -EDGE_MARGIN
    sin_beta = ball / np.sqrt(np.maximum(near ** 2 + ball ** 2, 1e-300))
    inside &= ~np.greater_equal.outer(sin_beta, phi_sin)         # beta >= phi: never inside
    crossed[sin_beta >= 1.0] = True                              # the spacecraft in the ball
    crossed &= ~inside
    # (R n - r) . n_k = [n, 1] . [R n_k, -r . n_k]
    rows = np.vstack([R * nHat_P.T, -(nHat_P @ r)])             # (4, k)
    out = np.einsum("bk,bk->k", sums @ rows, inside)
    for block, kk in zip(*np.nonzero(crossed)):
        dots = rows[:, kk] @ cells[:4, block]                    # (cells,) (R n - r) . n_k
        use = dots >= d[block] * phi_cos[kk]
        out[kk] += np.sum(w[block][use] * dots[use])
    return out
