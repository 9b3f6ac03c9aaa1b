"""The estimators' model of the CSS constellation (paper Eq. 5 and 25, noise-free).

Two measurement models, both from the same cosine-and-FOV law
(:func:`fmus.css_albedo.constellation.in_field_of_view`):

- per photodiode (:func:`photodiode_rows`, :class:`SunFromCurrents`): photodiode i delivers
  h_i(s) = k g_i (n_i . s) + bias_i when s is in its field of view, else bias_i, with
  g_i = I_max,i scale_i [A]. The filters compare each measured current less the albedo removed
  from it with h_i;
- the summed vector of Eq. 25 (below), kept for the paper's method.

For a unit sun vector s in B, photodiode i contributes I_max,i k (n_i . s) when s is inside its
field of view (n_i . s > 0 and n_i . s >= cos fov_i), with k = f (AU / d)^2 the shadow and distance
factor. The platform vector is

    y(s) = sum_i I_max,i k (n_i . s) n_i = k M(s) s,   M(s) = sum_{i lit by s} I_max,i n_i n_i^T.

y is not parallel to s unless the lit photodiodes are isotropic, which is why a normalised y_css
is a poor sun direction; the filters compare y_css with y(s) instead, and the SVD recovers s by
inverting the model (:class:`SunFromCss`).

The model is evaluated once or twice per step with one sun vector, where numpy's per-call cost
exceeds the arithmetic: it runs over the photodiodes in plain Python floats (:func:`_rows`).
"""

import math

import numpy as np

from ..common.constants import AU
from ..css_albedo.constellation import in_field_of_view


def _rows(constellation):
    """Per photodiode, cached on the constellation: (n1, n2, n3, threshold, g n1, g n2, g n3,
    g n1 n1, g n1 n2, g n1 n3, g n2 n2, g n2 n3, g n3 n3) with g = I_max times the scale factor
    [A]; n . s must exceed 0 and reach the threshold cos fov."""
    rows = getattr(constellation, "_css_model_rows", None)
    if rows is None:
        rows = []
        for n, g, cf in zip(constellation.normals_B.tolist(),
                            (constellation.i_max * constellation.scale).tolist(),
                            constellation.cos_fov.tolist()):
            n1, n2, n3 = n
            rows.append((n1, n2, n3, cf, g * n1, g * n2, g * n3, g * n1 * n1, g * n1 * n2,
                         g * n1 * n3, g * n2 * n2, g * n2 * n3, g * n3 * n3))
        constellation._css_model_rows = rows
    return rows


def predicted_vector(constellation, s_B, factor=1.0):
    """[A] (y1, y2, y3) the noise-free direct-sun CSS vector y(s) (Eq. 5, 25) for the unit vector
    ``s_B`` (3 floats); ``factor``: shadow fraction times (AU / d_sun)^2."""
    s1, s2, s3 = s_B
    y1 = y2 = y3 = 0.0
    for n1, n2, n3, cf, gn1, gn2, gn3, _, _, _, _, _, _ in _rows(constellation):
        c = n1 * s1 + n2 * s2 + n3 * s3
        if in_field_of_view(c, cf):
            y1 += c * gn1
            y2 += c * gn2
            y3 += c * gn3
    return (y1 * factor, y2 * factor, y3 * factor)


def vector_and_jacobian(constellation, s_B, factor=1.0):
    """(y(s) (3,), dy/ds = k M(s) as nested lists (3, 3)) in one pass over the photodiodes (the
    filter's measurement model and its Jacobian)."""
    s1, s2, s3 = s_B
    y1 = y2 = y3 = 0.0
    m11 = m12 = m13 = m22 = m23 = m33 = 0.0
    for n1, n2, n3, cf, gn1, gn2, gn3, g11, g12, g13, g22, g23, g33 in _rows(constellation):
        c = n1 * s1 + n2 * s2 + n3 * s3
        if in_field_of_view(c, cf):
            y1 += c * gn1
            y2 += c * gn2
            y3 += c * gn3
            m11 += g11
            m12 += g12
            m13 += g13
            m22 += g22
            m23 += g23
            m33 += g33
    k = factor
    return ((y1 * k, y2 * k, y3 * k),
            [[m11 * k, m12 * k, m13 * k], [m12 * k, m22 * k, m23 * k], [m13 * k, m23 * k, m33 * k]])


def flux_factor(shadow, sun_distance):
    """k = f (AU / d)^2 for the shadow fraction ``shadow`` and the distance [m] to the sun; 0 when
    there is no sun distance yet (an importer's start value of 0: no sun)."""
    d = float(sun_distance)
    return float(shadow) * (AU / d) ** 2 if d > 0.0 else 0.0


def _tangents(s):
    """Two unit vectors orthogonal to the unit vector ``s`` and to each other (3 floats each)."""
    s1, s2, s3 = s
    # cross with the coordinate axis least aligned with s
    if abs(s1) <= abs(s2) and abs(s1) <= abs(s3):
        u = (0.0, s3, -s2)                # s x e1, up to sign
    elif abs(s2) <= abs(s3):
        u = (-s3, 0.0, s1)
    else:
        u = (s2, -s1, 0.0)
    norm = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    u = (u[0] / norm, u[1] / norm, u[2] / norm)
    v = (s2 * u[2] - s3 * u[1], s3 * u[0] - s1 * u[2], s1 * u[1] - s2 * u[0])
    return u, v


def _sphere(n):
    """(n, 3) nearly uniform unit vectors (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


class SunFromCss:
    """Unit sun vector from a CSS vector y: the least-squares fit min |y - y(s)| over unit s.

    y(s) is linear for a fixed set L of lit photodiodes, y = k M_L s, but the set changes with s
    and the fields of view make y jump at their edges, so the fit is found in two steps:

    1. candidates: for every set L that occurs (collected once per constellation from 20,000
       directions) the normalised s_L = M_L^-1 y / k; the one whose *full model* y(s_L) (with its
       own lit set) is closest to y wins;
    2. refinement: Gauss-Newton on the sphere with the full model, a step kept only if it lowers
       the misfit (a step across a field-of-view edge that makes it worse is halved), until the
       step is below 1e-4 rad.

    Without noise this returns the true s (to 0.01 deg, tested). With noise, taking the set-wise solution only
    when its lit set is self-consistent (our first version) lost the fit near field-of-view edges:
    on the paper's layout with 2 % photodiode noise the mean error is 4.9 deg that way against
    2.9 deg for a full least-squares fit (measured with a general-purpose minimiser); this
    estimator is within 0.1 deg of the latter (tests/test_estimators.py).
    """

    def __init__(self, constellation, samples=20000):
        self.constellation = constellation
        c = _sphere(samples) @ constellation.normals_B.T
        on = in_field_of_view(c, constellation.cos_fov)
        patterns = np.unique(on, axis=0)
        weights = constellation.i_max * constellation.scale
        m = np.einsum("pk,ki,kj->pij", patterns * weights, constellation.normals_B,
                      constellation.normals_B)
        good = np.abs(np.linalg.det(m)) > 1e-9        # at least three independent normals
        # the inverses M_L^-1 stacked as rows, so that all candidates are one 2-D product
        self._inverses_flat = np.linalg.inv(m[good]).reshape(-1, 3)
        self._normals = constellation.normals_B
        self._weighted_normals = constellation.normals_B * weights[:, None]
        self._cos_fov = constellation.cos_fov
        self.last_matrix = np.eye(3)

    def _misfit(self, y, s, factor):
        """(|y - y(s)|^2, y(s), k M(s)) with the full model."""
        h, M = vector_and_jacobian(self.constellation, s, factor)
        r1, r2, r3 = y[0] - h[0], y[1] - h[1], y[2] - h[2]
        return r1 * r1 + r2 * r2 + r3 * r3, h, M

    def __call__(self, y_B, factor=1.0, iterations=6):
        """(3,) unit sun vector for ``y_B`` [A] and the flux factor k; ``None`` if y vanishes."""
        y = [float(v) for v in y_B]
        if not (y[0] * y[0] + y[1] * y[1] + y[2] * y[2] > 1e-18 and factor > 0.0):
            return None
        # 1. candidates, all sets at once (numpy: there are hundreds of them)
        y_arr = np.array(y)
        cand = (self._inverses_flat @ (y_arr / factor)).reshape(-1, 3)     # (p, 3)
        cand /= np.sqrt(np.einsum("pi,pi->p", cand, cand))[:, None]
        c = cand @ self._normals.T                                  # (p, k)
        residual = y_arr - factor * (np.where(in_field_of_view(c, self._cos_fov), c, 0.0)
                                     @ self._weighted_normals)
        best = int(np.argmin(np.einsum("pi,pi->p", residual, residual)))
        s = cand[best].tolist()
        cost, h, M = self._misfit(y, s, factor)
        # 2. Gauss-Newton on the sphere: s(d) = normalise(s + T d) with T = [t1 t2] a tangent
        #    basis; the Jacobian of y along it is k M T (M s has no part along the tangents)
        for _ in range(iterations):
            r = (y[0] - h[0], y[1] - h[1], y[2] - h[2])
            t1, t2 = _tangents(s)
            a = [M[i][0] * t1[0] + M[i][1] * t1[1] + M[i][2] * t1[2] for i in range(3)]
            b = [M[i][0] * t2[0] + M[i][1] * t2[1] + M[i][2] * t2[2] for i in range(3)]
            aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
            ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
            bb = b[0] * b[0] + b[1] * b[1] + b[2] * b[2]
            ar = a[0] * r[0] + a[1] * r[1] + a[2] * r[2]
            br = b[0] * r[0] + b[1] * r[1] + b[2] * r[2]
            det = aa * bb - ab * ab
            if not det > 1e-18:
                break
            d1, d2 = (bb * ar - ab * br) / det, (aa * br - ab * ar) / det
            if d1 * d1 + d2 * d2 < 1e-8:
                break            # converged: the step is below 1e-4 rad (0.006 deg)
            step, improved = 1.0, False
            for _halve in range(3):
                t = [s[i] + step * (d1 * t1[i] + d2 * t2[i]) for i in range(3)]
                norm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
                t = [t[0] / norm, t[1] / norm, t[2] / norm]
                new_cost, new_h, new_M = self._misfit(y, t, factor)
                if new_cost < cost:
                    improved = True
                    break
                step *= 0.5
            if not improved:
                break
            s, cost, h, M = t, new_cost, new_h, new_M
        self.last_matrix = np.array(M)                   # k M of the lit set at the solution
        return np.array(s)

    def angular_std(self, s_B, vector_std):
        """[rad] 1-sigma angular error of the last solution ``s_B`` for a CSS vector noise of
        ``vector_std`` [A] per component: the noise over the weaker tangent gain of k M (the
        smaller eigenvalue of M on the tangent plane of s)."""
        t1, t2 = _tangents(tuple(map(float, s_B)))
        M = self.last_matrix.tolist()
        Mt1 = [M[i][0] * t1[0] + M[i][1] * t1[1] + M[i][2] * t1[2] for i in range(3)]
        Mt2 = [M[i][0] * t2[0] + M[i][1] * t2[1] + M[i][2] * t2[2] for i in range(3)]
        a = t1[0] * Mt1[0] + t1[1] * Mt1[1] + t1[2] * Mt1[2]
        b = t1[0] * Mt2[0] + t1[1] * Mt2[1] + t1[2] * Mt2[2]
        d = t2[0] * Mt2[0] + t2[1] * Mt2[1] + t2[2] * Mt2[2]
        weaker = 0.5 * (a + d - math.sqrt((a - d) ** 2 + 4.0 * b * b))
        return vector_std / max(weaker, 1e-9)


# --- per photodiode ---------------------------------------------------------------------------
def photodiode_rows(constellation):
    """Per photodiode, cached on the constellation: (n1, n2, n3, cos fov, fov [rad], g [A],
    bias [A]) with g = I_max times the scale factor."""
    rows = getattr(constellation, "_photodiode_rows", None)
    if rows is None:
        rows = [(n[0], n[1], n[2], cf, f, g, b) for n, cf, f, g, b in zip(
            constellation.normals_B.tolist(), constellation.cos_fov.tolist(),
            constellation.fov.tolist(), (constellation.i_max * constellation.scale).tolist(),
            constellation.bias.tolist())]
        constellation._photodiode_rows = rows
    return rows


def direct_currents(constellation, s_B, factor=1.0):
    """[A] list (k,) of the noise-free direct-sun currents k g_i (n_i . s) in the field of view,
    else 0 (bias not included), for the unit sun vector ``s_B`` (3 floats) and the flux factor."""
    s1, s2, s3 = s_B
    out = []
    for n1, n2, n3, cf, _, g, _ in photodiode_rows(constellation):
        c = n1 * s1 + n2 * s2 + n3 * s3
        out.append(factor * g * c if in_field_of_view(c, cf) else 0.0)
    return out


class SunFromCurrents:
    """Unit sun vector from the photodiode currents: the weighted least-squares fit
    min_s sum_i w_i (z_i - h_i(s))^2 over unit s, with z_i the measured current less the albedo
    removed from it, h_i(s) the cosine-and-FOV model and w_i its inverse variance [1/A^2].

    1. start: the photodiodes that are clearly lit (z_i - bias_i > k g_i / 4: in a 60-deg field of
       view a lit photodiode delivers at least k g_i / 2) give a linear problem for the scaled
       vector v = k s, z_i - bias_i = g_i n_i . v, solved in closed form and normalised; with
       fewer than three independent normals, the direction of sum_i z_i n_i;
    2. Gauss-Newton on the sphere with the model, until the step is below 1e-4 rad; a step that
       raises the cost is halved. A photodiode that reads lit (as in 1.) keeps its cosine law
       past its field-of-view edge, so that a solution just outside its field of view is pulled
       back in (with the cut-off there, the cost jumps at the edge and a local method stops on
       the wrong side: 3 in 60 noisy fits against a general minimiser, before this).

    The result's covariance on the tangent plane of s is (J^T W J)^-1 with J the Jacobian along a
    tangent basis (t1, t2): the anisotropic error of the sun direction.
    """

    def __init__(self, constellation):
        self.constellation = constellation
        self.rows = photodiode_rows(constellation)

    def _cost(self, z, w, s, factor):
        """(sum w r^2, normal matrix (a, b, d) and gradient (u, v) along the tangents t1, t2 of
        s) for the unit vector ``s``."""
        s1, s2, s3 = s
        t1, t2 = _tangents(s)
        cost = a = b = d = u = v = 0.0
        for (n1, n2, n3, cf, _, g, bias), zi, wi in zip(self.rows, z, w):
            if wi <= 0.0:
                continue
            c = n1 * s1 + n2 * s2 + n3 * s3
            # a photodiode that reads lit (as in _start) is modelled by its cosine law across its
            # field-of-view edge too: the cost then pulls s back inside instead of jumping there
            if in_field_of_view(c, cf) or (c > 0.0 and zi - bias > 0.25 * factor * g):
                r = zi - bias - factor * g * c
                j1 = factor * g * (n1 * t1[0] + n2 * t1[1] + n3 * t1[2])
                j2 = factor * g * (n1 * t2[0] + n2 * t2[1] + n3 * t2[2])
                a += wi * j1 * j1
                b += wi * j1 * j2
                d += wi * j2 * j2
                u += wi * j1 * r
                v += wi * j2 * r
            else:
                r = zi - bias
            cost += wi * r * r
        return cost, (a, b, d), (u, v), (t1, t2)

    def _start(self, z, w, factor):
        m11 = m12 = m13 = m22 = m23 = m33 = q1 = q2 = q3 = 0.0
        y1 = y2 = y3 = 0.0
        count = 0
        for (n1, n2, n3, _, _, g, bias), zi, wi in zip(self.rows, z, w):
            if wi <= 0.0:
                continue
            x = zi - bias
            y1 += x * n1
            y2 += x * n2
            y3 += x * n3
            if x > 0.25 * factor * g:
                count += 1
                wg = wi * g * g
                m11 += wg * n1 * n1
                m12 += wg * n1 * n2
                m13 += wg * n1 * n3
                m22 += wg * n2 * n2
                m23 += wg * n2 * n3
                m33 += wg * n3 * n3
                wx = wi * g * x
                q1 += wx * n1
                q2 += wx * n2
                q3 += wx * n3
        if count >= 3:
            A, B, C = m22 * m33 - m23 * m23, m13 * m23 - m12 * m33, m12 * m23 - m13 * m22
            det = m11 * A + m12 * B + m13 * C
            scale = m11 * m22 * m33
            if scale > 0.0 and abs(det) > 1e-6 * scale:
                D, E, F = m11 * m33 - m13 * m13, m12 * m13 - m11 * m23, m11 * m22 - m12 * m12
                v = ((A * q1 + B * q2 + C * q3), (B * q1 + D * q2 + E * q3),
                     (C * q1 + E * q2 + F * q3))
                norm = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                if norm > 0.0:
                    return (v[0] / norm, v[1] / norm, v[2] / norm)
        norm = math.sqrt(y1 * y1 + y2 * y2 + y3 * y3)
        return None if norm == 0.0 else (y1 / norm, y2 / norm, y3 / norm)

    def __call__(self, z, weights, factor, iterations=8):
        """(s (3 floats), (t1, t2), P_t (2x2 nested list) [rad^2]) for the currents ``z`` [A]
        (k floats; NaN entries must carry weight 0) with ``weights`` [1/A^2] and the flux factor;
        ``None`` when nothing is lit or the fit is degenerate."""
        if not factor > 0.0:
            return None
        s = self._start(z, weights, factor)
        if s is None:
            return None
        cost, (a, b, d), (u, v), tangents = self._cost(z, weights, s, factor)
        for _ in range(iterations):
            det = a * d - b * b
            if not det > 1e-18:
                return None
            d1, d2 = (d * u - b * v) / det, (a * v - b * u) / det
            if d1 * d1 + d2 * d2 < 1e-8:
                break            # converged: the step is below 1e-4 rad (0.006 deg)
            t1, t2 = tangents
            step = 1.0
            for _halve in range(4):
                t = [s[i] + step * (d1 * t1[i] + d2 * t2[i]) for i in range(3)]
                norm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
                t = (t[0] / norm, t[1] / norm, t[2] / norm)
                new = self._cost(z, weights, t, factor)
                if new[0] < cost:
                    break
                step *= 0.5
            else:
                break
            s = t
            cost, (a, b, d), (u, v), tangents = new
        det = a * d - b * b
        if not det > 1e-18:
            return None
        return s, tangents, [[d / det, -b / det], [-b / det, a / det]]
