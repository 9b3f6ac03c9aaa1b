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
        """(gain (k,) [A], normals (k, 3), bias (k,) [A]) at ``state``."""
        b, ds, c1, c2 = self.block(state)
        gain = self.gain0 if ds is None else self.gain0 * (1.0 + ds)
        normals = self.normals0
        if c1 is not None:
            v = normals + c1[:, None] * self.t1 + c2[:, None] * self.t2
            normals = v / np.sqrt(1.0 + c1 * c1 + c2 * c2)[:, None]
        return gain, normals, self.bias0 + b

    def fill(self, H, state, idx, kg, cosine, s_B, slope=None):
        """The columns of these states in the rows ``H`` of the lit photodiodes ``idx`` whose
        model is kg (n' . s_B) + bias (``kg`` = k g (1 + ds), ``cosine`` = n' . s_B), times
        ``slope`` (the clipped reading's, or 1)."""
        rows = np.arange(idx.size)
        f = 1.0 if slope is None else slope
        base = self.offset
        H[rows, base + idx] = f
        if self.mode == "bias":
            return H
        b, ds, c1, c2 = self.block(state)
        H[rows, base + self.k + idx] = f * kg * cosine / (1.0 + ds[idx])
        if self.mode == "full":
            s = np.asarray(s_B, dtype=float)
            c1, c2 = c1[idx], c2[idx]
            norm = np.sqrt(1.0 + c1 * c1 + c2 * c2)
            # d n' / d c_j = (t_j - n' c_j / |v|) / |v|
            for j, (t, cj) in enumerate(((self.t1, c1), (self.t2, c2))):
                dn_s = (t[idx] @ s - cosine * cj / norm) / norm
                H[rows, base + (2 + j) * self.k + idx] = f * kg * dn_s
        return H

    def fill_dark(self, H, state, idx, slope, albedo):
        """The columns of the dark photodiodes ``idx``, read as max(0, bias + (1 + ds) a + e):
        ``slope`` Phi(mu / sigma) on the bias and, times the removed albedo ``albedo``, on ds."""
        rows = np.arange(idx.size)
        H[rows, self.offset + idx] = slope
        if self.mode != "bias":
            H[rows, self.offset + self.k + idx] = slope * albedo
        return H

    def published(self, state, constellation=None):
        """{output: list} of the calibration's estimates and their 1-sigma: the scale factor
        scale (1 + ds), the bias [A], the normals (k x 3, row-major) and the 1-sigma of each
        (the normal's: of its direction [rad], sqrt(var c1 + var c2))."""
        b, ds, c1, c2 = self.block(state)
        _, normals, bias = self.values(state)
        d = np.sqrt(np.maximum(state.P.diagonal()[self.offset:self.offset + self.size], 0.0))
        k = self.k
        zero = np.zeros(k)
        return {"css_scale_est": (self.scale0 * (1.0 if ds is None else 1.0 + ds)).tolist(),
                "css_bias_est": bias.tolist(), "css_normals_est_B": normals.ravel().tolist(),
                "css_bias_std": d[:k].tolist(),
                "css_scale_std": (self.scale0 * d[k:2 * k] if ds is not None else zero).tolist(),
                "css_normal_std": (np.sqrt(d[2 * k:3 * k] ** 2 + d[3 * k:] ** 2)
                                   if c1 is not None else zero).tolist()}
