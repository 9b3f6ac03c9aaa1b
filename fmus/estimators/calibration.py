"""Calibrating the photodiodes in flight (``calibrate`` = bias | bias_scale | full): each
photodiode's bias, scale factor and normal as filter states, one more part of the filter's state
(:mod:`fmus.estimators.parts`), read by the photodiode measurement model.

Per photodiode i, beside the constellation file's gain g_i = I_max,i scale_i, normal n_i and bias:

- ``bias``: b_i [A], the bias is bias_i + b_i;
- ``bias_scale``: and ds_i, the gain is g_i (1 + ds_i);
- ``full``: and two tilts (c1, c2) [rad] of the normal along the axes (t1, t2) of
  :func:`fmus.css_albedo.constellation.tangent_basis`: n_i' = (n_i + c1 t1 + c2 t2) / |.|.

The states are constant (the truth's calibration errors are: no random walk), start at 0 with the
1-sigma of the errors expected (``bias_std0`` [A], ``scale_std0``, ``misalignment_std0_deg``
[deg], the RMS of the normal's direction error, so each tilt's 1-sigma is it / sqrt 2).

What makes them observable: a lit photodiode's current measures g (1 + ds) (n' . s) + b against
the attitude the magnetometer and the gyro hold, the sun direction changing in B as the body
turns; a dark photodiode (eclipse, night, the sun outside its field of view) reads
max(0, b + albedo + e), where the albedo is the one removed (none over the night side): the bias
apart from the sun and, on the night side, apart from the albedo. A photodiode the sun never lit
keeps its scale's and tilts' prior covariance: that is what the covariance says of them.
"""

import math

import numpy as np

from ..css_albedo.constellation import tangent_basis

CALIBRATIONS = ("none", "bias", "bias_scale", "full")
_SIZES = {"bias": 1, "bias_scale": 2, "full": 4}


class CalibratedPhotodiodes:
    """The photodiode parameters as states: ``CalibratedPhotodiodes(constellation, mode,
    bias_std0, scale_std0, misalignment_std0_deg)``; the block is [b (k), ds (k), c1 (k),
    c2 (k)] (as many as the mode has)."""

    name = "photodiodes"
    has_bias = True

    def __init__(self, constellation, mode, bias_std0, scale_std0, misalignment_std0_deg):
        self.k = k = len(constellation)
        self.mode = mode
        self.size = _SIZES[mode] * k
        self.gain0 = constellation.i_max * constellation.scale
        self.normals0 = constellation.normals_B
        self.bias0 = constellation.bias
        self.scale0 = constellation.scale
        self.t1, self.t2 = tangent_basis(self.normals0)
        self.tangents_flat = np.concatenate((self.t1, self.t2))   # (2k, 3): t1 rows, t2 rows
        self.steps = (np.arange(4) * k)[:, None]                # the blocks' offsets, (4, 1)
        self._memo = None
        self.std0 = np.concatenate(
            [np.full(k, float(bias_std0))]
            + ([np.full(k, float(scale_std0))] if mode != "bias" else [])
            + ([np.full(2 * k, math.radians(misalignment_std0_deg) / math.sqrt(2.0))]
               if mode == "full" else []))
        self.rates = np.zeros(self.size)
        self.offset = None

    def initial(self):
        return np.zeros(self.size), self.std0

    def block(self, state):
        """(b, ds or None, c1 or None, c2 or None) of ``state``, each (k,)."""
        x = state.extra[self.offset - 6:self.offset - 6 + self.size]
        k = self.k
        b = x[:k]
        ds = x[k:2 * k] if self.mode != "bias" else None
        c = (x[2 * k:3 * k], x[3 * k:]) if self.mode == "full" else (None, None)
        return b, ds, c[0], c[1]

    def values(self, state):
        """(gain (k,) [A], normals (k, 3), bias (k,) [A]) at ``state`` (read-only arrays: the
        last ones are kept, and given again while the calibration states are the same)."""
        return self._at(state)[0]

    def _at(self, state):
        """(values, (1 + ds, (c1, c2) / |v|, |v|) or None): :meth:`values` and what the rows'
        columns need, kept for the calibration states they were formed at (these change only
        at an update, while a step reads them two to three times)."""
        x = state.extra[self.offset - 6:self.offset - 6 + self.size]
        memo = self._memo
        if memo is not None and (memo[0] == x).all():
            return memo[1]
        k = self.k
        bias = self.bias0 + x[:k]
        gain, normals, parts = self.gain0, self.normals0, None
        if self.mode != "bias":
            one_ds = 1.0 + x[k:2 * k]
            gain = self.gain0 * one_ds
            parts = (one_ds, None, None)
        if self.mode == "full":
            c = x[2 * k:].reshape(2, k)                          # (c1; c2), a view
            v = self.normals0 + c[0][:, None] * self.t1 + c[1][:, None] * self.t2
            cc = c * c
            norm = np.sqrt(1.0 + cc[0] + cc[1])
            normals = v / norm[:, None]
            parts = (one_ds, c / norm, norm)
        for kept in (gain, normals, bias):
            kept.flags.writeable = False                         # shared by the readers
        found = ((gain, normals, bias), parts)
        self._memo = (x.copy(), found)
        return found

    def gain_ratio(self, state):
        """(k,) 1 + ds at ``state``, the gain over the constellation file's (None in the bias
        mode: 1)."""
        parts = self._at(state)[1]
        return None if parts is None else parts[0]

    def _at_bias(self, H, idx):
        """(m,) flat indices into ``H`` (C-contiguous rows) of the bias columns of the rows of
        the photodiodes ``idx``; the other states' columns are ``self.steps`` further."""
        n = H.shape[1]
        at = np.arange(self.offset, self.offset + idx.size * n, n)
        at += idx
        return at

    def fill(self, H, state, idx, kg, cosine, s_B, slope=None):
        """The columns of these states in the rows ``H`` (C-contiguous) of the lit photodiodes
        ``idx`` whose model is kg (n' . s_B) + bias (``kg`` = k g (1 + ds), ``cosine`` =
        n' . s_B), times ``slope`` (the clipped reading's, or 1): 1 on the bias,
        kg (n' . s) / (1 + ds) on ds, kg (d n' / d c_j) . s on the tilts, with
        d n' / d c_j = (t_j - n' c_j / |v|) / |v|, v = n + c1 t1 + c2 t2; one scattered
        assignment."""
        at = self._at_bias(H, idx)
        if self.mode == "bias":
            H.put(at, 1.0 if slope is None else slope)
            return H
        one_ds, c_norm, norm = self._at(state)[1]
        fkg = kg if slope is None else slope * kg
        full = self.mode == "full"
        V = np.empty((4 if full else 2, idx.size))
        V[0] = 1.0 if slope is None else slope
        np.multiply(fkg, cosine, out=V[1])
        V[1] /= one_ds.take(idx)
        if full:
            dn = V[2:]                                       # (2, m): t_j . s first
            np.take((self.tangents_flat @ np.asarray(s_B, dtype=float)).reshape(2, self.k), idx,
                    axis=1, out=dn)
            dn -= cosine * c_norm.take(idx, axis=1)
            dn /= norm.take(idx)
            dn *= fkg
        H.put(at + self.steps[:V.shape[0]], V)
        return H

    def fill_dark(self, H, state, idx, slope, albedo):
        """The columns of the dark photodiodes ``idx`` (rows of ``H``, C-contiguous), read as
        max(0, bias + (1 + ds) a + e): ``slope`` Phi(mu / sigma) on the bias and, times the
        removed albedo ``albedo``, on ds."""
        at = self._at_bias(H, idx)
        if self.mode == "bias":
            H.put(at, slope)
            return H
        V = np.empty((2, idx.size))
        V[0] = slope
        np.multiply(slope, albedo, out=V[1])
        H.put(at + self.steps[:2], V)
        return H

    def published(self, state, constellation=None):
        """{output: list} of the calibration's estimates and their 1-sigma: the scale factor
        scale (1 + ds), the bias [A], the normals (k x 3, row-major) and the 1-sigma of each
        (the normal's: of its direction [rad], sqrt(var c1 + var c2))."""
        (_, normals, bias), parts = self._at(state)
        var = np.maximum(state.P.diagonal()[self.offset:self.offset + self.size], 0.0)
        d = np.sqrt(var)
        k = self.k
        zero = [0.0] * k
        return {"css_scale_est": (self.scale0 * parts[0]).tolist() if parts else
                self.scale0.tolist(),
                "css_bias_est": bias.tolist(), "css_normals_est_B": normals.ravel().tolist(),
                "css_bias_std": d[:k].tolist(),
                "css_scale_std": (self.scale0 * d[k:2 * k]).tolist() if parts else zero,
                "css_normal_std": np.sqrt(var[2 * k:3 * k] + var[3 * k:]).tolist()
                if self.mode == "full" else zero}
