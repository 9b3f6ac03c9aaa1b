"""How the attitude filters correct their prediction (paper Sec. III): the update policies.

- :class:`EkfUpdate`: the extended Kalman update (Eq. 16-20) with the rows of its measurement
  models, each gated on its own (a vector sensor as a block, photodiodes one by one) against the
  prior, then one update with all that passed; optionally iterated (Gauss-Newton on the prior:
  the rows taken again at the updated estimate, dx_i+1 = K_i (z - h(x_i) + H_i dx_i)).
- :class:`SvdUpdate`: the single-frame SVD (Eq. 21) replaces the attitude and its covariance; the
  gyro bias is *not* estimated (it stays 0, its covariance the prior's), so that the covariance
  carries what an unknown bias does to the attitude between two solutions.
- The SVD-aided EKF (Eq. 22-24) is :class:`EkfUpdate` with one pseudo-measurement,
  :class:`SvdAttitude`: the SVD's attitude against the estimate, H = [I 0] on the rotation error,
  R = the solution's covariance.

A policy's ``update(core, sample)`` changes ``core.state`` and returns the innovations to publish
(innov_css_B, innov_tam_B, innov_sigma); the counters it keeps are the core's.
"""

import numpy as np

from ..common.attitude import mrp_kinematics
from .kalman import solve_update
from .measurements import MeasurementModel
from .rotation import rotation_vector_between

_ZERO3 = (0.0, 0.0, 0.0)


def apply_correction(propagator, state, dx):
    """The state corrected by ``dx`` (n,) in its error coordinates (the attitude by the
    propagator's plus, then its set switched with the covariance mapped)."""
    state.sigma = propagator.plus(state.sigma, dx[:3])
    state.bias = state.bias + dx[3:6]
    if state.extra.size:
        state.extra = state.extra + dx[6:]
    state.sigma, state.P = propagator.finish(state.sigma, state.P)


class SvdAttitude(MeasurementModel):
    """The single-frame SVD attitude as a measurement of the attitude (the SVD-aided EKF): the
    innovation is the rotation from the estimate to the SVD's attitude, H = I on the rotation
    error, R = the SVD solution's covariance P_theta [rad^2]. ``solution``: (sigma, P_theta) of
    this step, set by the policy."""

    kind = "svd"
    gain_applied = True

    def __init__(self, n):
        self.n = n
        self.solution = None

    def select(self, state, sample):
        return None if self.solution is None else np.arange(3)

    def measure(self, sample, idx):
        return np.zeros(3)

    def predict(self, state, sample, idx):
        return -rotation_vector_between(state.sigma, self.solution[0])

    def variance(self, state, sample, idx):
        return self.solution[1]

    def rows(self, state, sample, G=None):
        if self.solution is None:
            return None
        z, sigma = np.asarray(self.solution[0], dtype=float), np.asarray(state.sigma)
        shadow = -z / (z @ z)
        # published: the MRP difference, the SVD's attitude in the set nearer the estimate
        self.mrp_innovation = (shadow if np.linalg.norm(shadow - sigma) < np.linalg.norm(
            z - sigma) else z) - sigma
        H = np.eye(3) if G is None else np.array(G)            # on the attitude only
        return (rotation_vector_between(state.sigma, self.solution[0]), H, self.solution[1],
                np.arange(3))


class EkfUpdate:
    """The EKF policy over ``models`` (:mod:`fmus.estimators.measurements`), ``gate`` the squared
    Mahalanobis distance beyond which a measurement is refused (0: off), ``iterations`` >= 1."""

    def __init__(self, models, gate, iterations=1, solver=None):
        self.models = models
        self.gate = float(gate)
        self.iterations = int(iterations)
        self.solver = solver                       # the SVD of the SVD-aided EKF, or None
        self.pseudo = next((m for m in models if isinstance(m, SvdAttitude)), None)

    def _model_rows(self, core, state, sample):
        """[(model, e, H, R, idx)] of the models that measured, their rows on the propagator's
        coordinates."""
        G = core.propagator.gain(state.sigma)
        found = []
        for model in self.models:
            out = model.rows(state, sample, G)
            if out is not None:
                if not model.gain_applied and not core.propagator.multiplicative:
                    out[1][:, :3] = out[1][:, :3] @ np.array(G)     # rows on dtheta: times G
                found.append((model,) + out)
        return found

    def _rows(self, core, state, sample, count):
        """(e, H, HP, S, innovations) of the rows of every model that pass their gates at
        ``state`` (None if none), with H P and S = H P H^T + R formed once for the gates and the
        update; the gates use the prior's covariance; the refusals are counted in the core with
        ``count``."""
        found = self._model_rows(core, state, sample)
        if not found:
            return None
        if len(found) > 1:
            e = np.concatenate([f[1] for f in found])
            H = _stacked([f[2] for f in found], core.state.P.shape[0])
        else:
            e, H = found[0][1], found[0][2]
        P = core.state.P
        w = H.shape[1]                           # the rows act on the first w states
        HP = H @ P[:w]
        S = HP[:, :w] @ H.T
        diagonal = S.reshape(-1)[::e.size + 1]   # a view of S's diagonal
        refused, innov, i = [], {}, 0             # refused: (start, mask of the kept rows)
        for model, e_m, _, R, idx in found:
            m = e_m.size
            j = i + m
            if model.block:
                if getattr(model, "R_diagonal", None) is not None:
                    diagonal[i:j] += model.R_diagonal      # (R = diag: the same sums)
                    block = S[i:j, i:j]
                else:
                    block = S[i:j, i:j]
                    block += R
                ok = self.gate <= 0.0 or mahalanobis2(block, e_m) <= self.gate
                if ok:
                    innov[model.kind] = (e_m, idx)
                else:
                    core.rejected += 1 if count else 0
                    refused.append((i, np.zeros(m, dtype=bool)))
            else:
                d = diagonal[i:j]
                d += R
                used = m
                if self.gate > 0.0:
                    ok = e_m * e_m <= self.gate * d
                    used = int(np.count_nonzero(ok))
                    if used < m:
                        refused.append((i, ok))
                        e_m, idx = e_m[ok], idx[ok]
                if count:
                    core.css_rejected += m - used
                    core.css_used = used
                innov[model.kind] = (e_m, idx)
            i = j
        if refused:
            keep = np.ones(e.size, dtype=bool)
            for start, ok in refused:
                keep[start:start + ok.size] = ok
            if not keep.any():
                return None, innov
            e, H, HP, S = e[keep], H[keep], HP[keep], S[np.ix_(keep, keep)]
        return (e, H, HP, S), innov

    def update(self, core, sample):
        core.css_used = 0
        if self.solver is not None:
            self.pseudo.solution = self.solver.solve(sample) if sample.factor > 0.0 else None
        prior = core.state
        dx = None
        innov = {}
        for i in range(self.iterations):
            state = prior if i == 0 else _corrected(core.propagator, prior, dx)
            out = self._rows(core, state, sample, count=i == 0)
            if out is None:
                break
            rows, found = out
            innov = found if i == 0 else innov
            if rows is None:
                break
            e, H, HP, S = rows
            new, P, ok, _ = solve_update(prior.P, HP, S,
                                         e if dx is None else e + H @ dx[:H.shape[1]])
            if not ok:
                core.rejected += 1
                return self._published(core, innov)
            if self.iterations == 1:
                dx = new
                break
            step = float(np.abs(new[:3] - (0.0 if dx is None else dx[:3])).max())
            dx = new
            if step < 1e-6:
                break
        if dx is None:
            return self._published(core, innov)
        prior.P = P
        apply_correction(core.propagator, prior, dx)
        return self._published(core, innov)

    def _published(self, core, innov):
        css = innov.get("css")
        if css is not None and css[0].size and css[0].size == css[1].size and \
                core.css_measurement == "photodiodes":
            innov_css = tuple((css[0] @ core.constellation.normals_B[css[1]]).tolist())
        elif css is not None and css[0].size == 3:
            innov_css = tuple(css[0].tolist())
        else:
            innov_css = _ZERO3
        tam = innov.get("tam")
        svd = tuple(self.pseudo.mrp_innovation.tolist()) if "svd" in innov else _ZERO3
        return innov_css, tuple(tam[0].tolist()) if tam else _ZERO3, svd


def _stacked(blocks, n):
    """The rows of the models one above the other: each block acts on the first 3 states (the
    attitude) or on all n; the narrower ones are padded when the widths differ."""
    if len(blocks) == 1:
        return blocks[0]
    if any(b.shape[1] != blocks[0].shape[1] for b in blocks):
        padded = []
        for b in blocks:
            if b.shape[1] < n:
                full = np.zeros((b.shape[0], n))
                full[:, :b.shape[1]] = b
                b = full
            padded.append(b)
        blocks = padded
    return np.concatenate(blocks)


def mahalanobis2(S, e):
    """e^T S^-1 e for a symmetric positive definite S (closed form for 3 x 3, the vector
    sensors' blocks)."""
    if e.size != 3:
        return float(e @ np.linalg.solve(S, e))
    (a, b, c), (_, d, f), (_, _, g) = S.tolist()
    x, y, z = e.tolist()
    A, B, C = d * g - f * f, c * f - b * g, b * f - c * d
    det = a * A + b * B + c * C
    D, E, F = a * g - c * c, b * c - a * f, a * d - b * b
    return (x * (A * x + B * y + C * z) + y * (B * x + D * y + E * z)
            + z * (C * x + E * y + F * z)) / det


def _corrected(propagator, prior, dx):
    """A copy of ``prior`` corrected by ``dx`` (the iterate of an iterated update)."""
    state = type(prior)(prior.P.shape[0])
    state.sigma, state.bias, state.extra, state.P = prior.sigma, prior.bias, prior.extra, prior.P
    state.sigma = propagator.plus(prior.sigma, dx[:3])
    state.bias = prior.bias + dx[3:6]
    state.extra = prior.extra + dx[6:]
    return state


class SvdUpdate:
    """The single-frame SVD policy (module docstring); ``bias_std0`` [rad/s]: the covariance of
    the bias it does not estimate."""

    def __init__(self, solver, bias_std0):
        self.solver = solver
        self.bias_var = float(bias_std0) ** 2

    def update(self, core, sample):
        solution = self.solver.solve(sample) if sample.factor > 0.0 else None
        if solution is None:
            return _ZERO3, _ZERO3, _ZERO3      # eclipse, bad data: keep the prediction
        state = core.state
        sigma, P_theta = solution
        state.sigma = np.asarray(sigma, dtype=float)
        P = np.zeros_like(state.P)
        if core.propagator.multiplicative:
            P[:3, :3] = P_theta
        else:
            B = mrp_kinematics(state.sigma)
            P[:3, :3] = B @ P_theta @ B.T / 16.0
        P[3:6, 3:6] = np.eye(3) * self.bias_var
        state.P = P
        state.bias = np.zeros(3)
        return _ZERO3, _ZERO3, _ZERO3
