"""Errors of a run, computed from its MCAP log (the paper's Table 4 and Table 5 metrics).

Albedo (Table 4): the reference is the noise-free albedo part of the CSS vector of the CSS
instance (``css.albedo_B``, in B). For each estimate e(t) (a model's albedo_B, an estimator's
albedo_est_B, or the raw measurement albedo_meas_B) we report over t in (0, until]

- ``rms_norm``: sqrt(mean |e - ref|^2), the RMS of the norm of the 3-vector error, and
- ``rms_component``: sqrt(mean over t and the 3 components of (e - ref)^2).

The paper does not say which it uses (nor its units); we give both.

Attitude (Table 5): the principal angle between the estimated and the true attitude, its mean
over [0, until] in degrees, and the part about the sun line |dtheta . s_B| (unobservable from
sun vectors alone) and the rest.
"""

import math

import numpy as np

from fmus.estimators.rotation import attitude_error, rotation_gain as _rotation_gain


def _dcm_many(sigma):
    """(n, 3, 3) DCMs of the (n, 3) MRPs (:func:`fmus.common.attitude.mrp_to_dcm` row by row)."""
    s2 = np.einsum("ij,ij->i", sigma, sigma)
    x, y, z = sigma.T
    zero = np.zeros_like(x)
    st = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    return np.eye(3) + (8.0 * st @ st - 4.0 * (1.0 - s2)[:, None, None] * st) / \
        ((1.0 + s2) ** 2)[:, None, None]


def _quat_many(d):
    """(n, 4) quaternions (x, y, z, w), w >= 0, of (n, 3, 3) DCMs by Shepperd's method
    (:func:`fmus.common.attitude.dcm_to_quat` row by row)."""
    c = d.reshape(-1, 9).T
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = c
    tr = c00 + c11 + c22
    b2 = np.stack([(1 + 2 * c00 - tr) / 4, (1 + 2 * c11 - tr) / 4, (1 + 2 * c22 - tr) / 4,
                   (1 + tr) / 4], axis=1)
    pick = np.argmax(b2, axis=1)        # the first of equal largest, as max(range(4)) takes
    big = np.sqrt(b2[np.arange(len(pick)), pick])
    f = 4 * big
    a01, s01 = c01 + c10, c01 - c10
    a02, s20 = c20 + c02, c20 - c02
    a12, s12 = c12 + c21, c12 - c21
    choices = [np.stack([big, a01 / f, a02 / f, s12 / f], axis=1),
               np.stack([a01 / f, big, a12 / f, s20 / f], axis=1),
               np.stack([a02 / f, a12 / f, big, s01 / f], axis=1),
               np.stack([s12 / f, s20 / f, s01 / f, big], axis=1)]
    q = np.choose(pick[:, None], choices)
    return np.where(q[:, 3:] >= 0.0, q, -q)


def attitude_error_many(sigma_est, sigma_true):
    """(angles (n,) [rad], rotation vectors (n, 3) [rad] in B) of (n, 3) estimates relative to
    (n, 3) truths: :func:`fmus.estimators.attitude_filter.attitude_error` row by row, equal to
    it to rounding (tests/test_timing.py: 1e-12)."""
    q = _quat_many(_dcm_many(sigma_est) @ np.transpose(_dcm_many(sigma_true), (0, 2, 1)))
    angle = 2.0 * np.arctan2(np.linalg.norm(q[:, :3], axis=1), q[:, 3])
    scale = np.where(angle > 1e-12, angle / np.maximum(1e-300, np.sin(angle / 2.0)), 2.0)
    return angle, q[:, :3] * scale[:, None]


def _window(data, until, after=0.0):
    t = data["time"]
    return (t > after + 1e-9) & (t <= until + 1e-9)


def albedo_errors(log, reference="css", estimates=(), until=1000.0, after=0.0):
    """{name: {"rms_norm": .., "rms_component": ..}} for signals "instance.field" against the
    reference instance's albedo_B, over after < t <= until."""
    ref = log.instance(reference, keys=("time", "albedo_B"))
    keep = _window(ref, until, after)
    truth = ref["albedo_B"][keep]
    out = {}
    for spec in estimates:
        t, values = log.signal(spec)
        err = values[keep] - truth
        out[spec] = {"rms_norm": float(math.sqrt(np.mean(np.sum(err ** 2, axis=1)))),
                     "rms_component": float(math.sqrt(np.mean(err ** 2)))}
    return out


def attitude_errors(log, estimate="filter", truth="truth", css="css", until=1000.0):
    """{"mean_deg", "rms_deg", "max_deg", "final_deg", "sun_line_mean_deg", "other_mean_deg",
    "series_deg"} of the filter's attitude error."""
    est = log.instance(estimate, keys=("sigma_BN_est",))
    tru = log.instance(truth, keys=("time", "sigma_BN"))
    sun = log.instance(css, keys=("sHat_B",))["sHat_B"] if css else None
    keep = np.flatnonzero((tru["time"] >= 0.0) & (tru["time"] <= until + 1e-9))
    angle, vec = attitude_error_many(np.asarray(est["sigma_BN_est"], dtype=float)[keep],
                                     np.asarray(tru["sigma_BN"], dtype=float)[keep])
    along = across = ()
    if sun is not None and keep.size:
        part = np.abs(np.einsum("ij,ij->i", vec, np.asarray(sun, dtype=float)[keep]))
        along = np.degrees(part)
        across = np.degrees(np.sqrt(np.maximum(0.0, angle * angle - part * part)))
    a = np.degrees(angle)
    out = {"mean_deg": float(a.mean()), "rms_deg": float(math.sqrt(np.mean(a ** 2))),
           "max_deg": float(a.max()), "final_deg": float(a[-1]), "series_deg": a}
    if len(along):
        out["sun_line_mean_deg"] = float(np.mean(along))
        out["other_mean_deg"] = float(np.mean(across))
    return out


def mrp_covariance(est, k):
    """(3, 3) MRP covariance of the filter at log sample ``k`` from its logged diagonal and
    off-diagonal outputs (``est``: the filter's instance of a log)."""
    diag, off = est["P_sigma_diag"][k], est["P_sigma_offdiag"][k]
    P = np.diag(np.asarray(diag, dtype=float))
    P[0, 1] = P[1, 0] = off[0]
    P[0, 2] = P[2, 0] = off[1]
    P[1, 2] = P[2, 1] = off[2]
    return P


def consistency(log, estimate="filter", truth="truth", css="css", until=None):
    """{"nees": (n,), "sun_line_deg": (n,), "sun_line_std_deg": (n,), "sun_line_inside_3sigma"}
    of the filter against the truth: the NEES of its MRP with its logged covariance (the truth
    taken in the MRP set nearer the estimate), the signed error about the sun line [deg] and the
    filter's own 1-sigma about it, sqrt(s^T G P G^T s) with G the MRP's rotation gain, and the
    fraction of sunlit samples whose error about the sun line is within 3 sigma."""
    est, tru = log.instance(estimate), log.instance(truth)
    sun = log.instance(css)["sHat_B"]
    n = len(est["time"]) if until is None else int(np.sum(est["time"] <= until + 1e-9))
    nees, along, std = [], [], []
    for k in range(n):
        e, t = np.asarray(est["sigma_BN_est"][k]), np.asarray(tru["sigma_BN"][k])
        shadow = -t / (t @ t)
        if np.linalg.norm(e - shadow) < np.linalg.norm(e - t):
            t = shadow
        P = mrp_covariance(est, k)
        d = e - t
        nees.append(float(d @ np.linalg.solve(P, d)))
        _, vec = attitude_error(e, tru["sigma_BN"][k])
        s_B = np.asarray(sun[k], dtype=float)
        along.append(math.degrees(float(vec @ s_B)))
        # the rotation angle about s_B of a change d sigma is s^T G d sigma
        g = np.array(_rotation_gain(*e.tolist())).T @ s_B
        std.append(math.degrees(math.sqrt(max(0.0, float(g @ P @ g)))))
    along, std = np.array(along), np.array(std)
    lit = np.linalg.norm(np.asarray(sun[:n], dtype=float), axis=1) > 0.5
    inside = float(np.mean(np.abs(along[lit]) <= 3.0 * std[lit])) if lit.any() else float("nan")
    return {"nees": np.array(nees), "sun_line_deg": along, "sun_line_std_deg": std,
            "sun_line_inside_3sigma": inside}


#: the models whose topics :func:`summary_lines` reads (the rest of a log need not be decoded)
SUMMARY_MODELS = ("AttitudeTruth", "CssAlbedo", "AttitudeFilter", "ArAlbedoEstimator")


def summary_topics(topic, schema_name):
    """True for the topics :func:`summary_lines` and a campaign's metrics read: the instances of
    :data:`SUMMARY_MODELS` (a ``keep`` of ``read_log`` and ``master.run``)."""
    return schema_name.split(".")[-1] in SUMMARY_MODELS


def covariance_bounds(log, estimate="filter", truth="truth", after=100.0, until=1000.0):
    """How the filter's published covariance bounds its error, over after < t <= until:
    {"inside_3sigma": fraction of the steps whose rotation error (body frame, each axis) is
    within 3 sigma of that axis, "mean_3sigma_deg": the mean of 3 sqrt(trace(P_theta) / 3), the
    3-sigma of the RMS axis, "mean_error_deg", "ratio": mean_3sigma / mean_error} with P_theta =
    G P_sigma G^T the published MRP covariance seen as a rotation (G the MRP's rotation gain)."""
    est, tru = log.instance(estimate), log.instance(truth)
    t = est["time"]
    inside, bound, error = [], [], []
    for k in np.flatnonzero((t > after + 1e-9) & (t <= until + 1e-9)):
        e = np.asarray(est["sigma_BN_est"][k], dtype=float)
        angle, vec = attitude_error(e, tru["sigma_BN"][k])
        G = np.array(_rotation_gain(*e.tolist()))
        P = G @ mrp_covariance(est, k) @ G.T
        sigma = np.sqrt(np.maximum(np.diag(P), 0.0))
        inside.append(bool(np.all(np.abs(vec) <= 3.0 * sigma)))
        bound.append(math.degrees(3.0 * math.sqrt(max(0.0, float(np.trace(P))) / 3.0)))
        error.append(math.degrees(angle))
    mean_bound, mean_error = float(np.mean(bound)), float(np.mean(error))
    return {"inside_3sigma": float(np.mean(inside)), "mean_3sigma_deg": mean_bound,
            "mean_error_deg": mean_error, "ratio": mean_bound / mean_error}


def calibration_errors(log, estimate="filter", css="css"):
    """The filter's calibration of the photodiodes against the truth CssAlbedo's, per logged
    step: {"time": (n,), "scale_rms": (n,) [1], "bias_rms": (n,) [A], "normal_rms_deg": (n,),
    and the same of the filter's own 1-sigma ("scale_sigma_rms", "bias_sigma_rms",
    "normal_sigma_rms_deg")}: RMS over the photodiodes of the scale-factor error, the bias error
    and the angle between the estimated and the true normal."""
    est, tru = log.instance(estimate), log.instance(css)
    k = tru["scale_true"].shape[1]
    n_est = est["css_normals_est_B"].reshape(-1, k, 3)
    n_true = tru["normals_true_B"].reshape(-1, k, 3)
    cosine = np.clip(np.sum(n_est * n_true, axis=2), -1.0, 1.0)

    def rms(a):
        return np.sqrt(np.mean(np.square(a), axis=1))
    return {"time": est["time"], "scale_rms": rms(est["css_scale_est"] - tru["scale_true"]),
            "bias_rms": rms(est["css_bias_est"] - tru["bias_true"]),
            "normal_rms_deg": np.degrees(rms(np.arccos(cosine))),
            "scale_sigma_rms": rms(est["css_scale_std"]), "bias_sigma_rms": rms(est["css_bias_std"]),
            "normal_sigma_rms_deg": np.degrees(rms(est["css_normal_std"]))}


def summary_lines(log, until=None):
    """Short result lines for a finished run: every attitude filter against the truth, every
    albedo estimator against the CSS instance's albedo (when those instances are in the log)."""
    topics = log.topics
    models = {name[1:]: t.schema_name.split(".")[-1] for name, t in topics.items()}
    truth = next((n for n, m in models.items() if m == "AttitudeTruth"), None)
    css = next((n for n, m in models.items() if m == "CssAlbedo"), None)
    end = until if until is not None else max(
        (t.messages[-1]["time"] for t in topics.values() if t.messages and "time" in t.messages[-1]),
        default=0.0)
    lines = []
    for name, model in models.items():
        if model == "AttitudeFilter" and truth:
            e = attitude_errors(log, name, truth, css, until=end)
            text = (f"{name}: attitude error mean {e['mean_deg']:.3f} deg, final "
                    f"{e['final_deg']:.3f} deg over {end:g} s")
            if "sun_line_mean_deg" in e:
                text += f" (about the sun line {e['sun_line_mean_deg']:.3f} deg)"
            lines.append(text)
            filt = log.instance(name, keys=("css_bias_std",))
            if css and "css_bias_std" in filt and np.any(filt["css_bias_std"][-1] > 0.0) \
                    and "scale_true" in log.instance(css, keys=("scale_true",)):
                c = calibration_errors(log, name, css)
                lines.append(f"{name}: photodiode calibration at {end:g} s, RMS error: scale "
                             f"{100 * c['scale_rms'][-1]:.2f} %, bias "
                             f"{1e3 * c['bias_rms'][-1]:.2f} mA, normal "
                             f"{c['normal_rms_deg'][-1]:.2f} deg")
        elif model == "ArAlbedoEstimator" and css and end > 0:
            err = albedo_errors(log, css, [f"{name}.albedo_est_B", f"{name}.albedo_meas_B"], end)
            est, raw = err[f"{name}.albedo_est_B"], err[f"{name}.albedo_meas_B"]
            lines.append(f"{name}: albedo RMS error {est['rms_norm']:.4f} A (raw measurement "
                         f"{raw['rms_norm']:.4f} A) over {end:g} s")
    return lines
