"""The attitude filter of a run replayed from its log, for what the log does not hold: the full
covariance (the NEES of every state, photodiode calibrations included).

The filter core is built with the parameters the log's metadata records and stepped with the
logged values its inputs were connected to, in the master's order (the sources that step before
the filter hand over the new sample). :func:`replay_filter` checks that the replay gives the
logged estimates (to 1e-12), so what it reports is the run's own filter.
"""

import json

import numpy as np

from fmus.css_albedo.constellation import Constellation
from fmus.estimators.attitude_filter import DEFAULTS, AttitudeFilterCore
from fmus.estimators.rotation import rotation_vector_between

#: the filter's inputs and the logged signal each is connected to in the paper scenarios
INPUTS = {"omega_meas_B": "truth.omega_meas_B", "B_meas_B": "truth.B_meas_B",
          "sHat_N": "orbit.sHat_N", "B_N": "orbit.B_N", "shadow": "orbit.shadow",
          "sun_distance": "orbit.sun_distance", "r_BN_N": "orbit.r_BN_N", "gmst": "orbit.gmst",
          "I": "css.I", "y_corr_B": "css.y_css_B"}


class ReplayError(RuntimeError):
    """The replay does not reproduce the logged filter."""


def _signals(log, instance):
    """{input: (n, m) array} of the filter's inputs, from the scenario text's connections."""
    text = log.metadata["albedo-cosim"]["scenario"]
    wiring = dict(INPUTS)
    for source in ("model4", "ar"):
        if f'"{source}.I_albedo' in text or f"{source}.I_albedo_est -> {instance}" in text:
            wiring["I_albedo"] = f"{source}.I_albedo" if source == "model4" else "ar.I_albedo_est"
            wiring["albedo_B"] = "model4.albedo_B" if source == "model4" else None
        if f"{source}.I_albedo_var -> {instance}.I_albedo_var" in text:
            wiring["I_albedo_var"] = f"{source}.I_albedo_var"
    out, decoded = {}, {}
    for name, spec in wiring.items():
        if spec is None:
            continue
        inst, _, var = spec.partition(".")
        if inst not in decoded:                     # each topic decoded once
            decoded[inst] = log.instance(inst)
        values = decoded[inst][var]
        out[name] = values if values.ndim == 2 else values[:, None]
    return out


def replay_filter(log, instance="filter", every=None, overrides=None):
    """Yield (k, core) for every logged step k >= 1 after the core has stepped to it (``every``:
    check the replay against the log every so many steps; default: at each). ``overrides``
    {parameter: value}: replay a filter with these parameters changed instead, open loop (the
    logged inputs; not checked against the log, which another filter made)."""
    meta = log.metadata["albedo-cosim"]
    params = {k: v for k, v in json.loads(meta["parameters"])[instance].items() if k in DEFAULTS}
    for name, value in (overrides or {}).items():
        if name not in DEFAULTS:
            raise ValueError(f"replay override {name!r}: not a filter parameter (one of "
                             f"{', '.join(sorted(DEFAULTS))})")
        params[name] = value
    core = AttitudeFilterCore(Constellation.default(), **params)
    logged = log.instance(instance)
    truth = log.instance("truth")
    s = _signals(log, instance)
    dt = float(meta["step_size_s"])
    zero3 = np.zeros(3)
    core.start(truth["sigma_BN"][0], s["omega_meas_B"][0])
    for k in range(1, len(logged["time"])):
        core.step(dt, s["omega_meas_B"][k], s["y_corr_B"][k], s["B_meas_B"][k], s["sHat_N"][k],
                  s["B_N"][k], s["shadow"][k][0], s["sun_distance"][k][0],
                  s["albedo_B"][k] if "albedo_B" in s else zero3, s["I"][k].tolist(),
                  s["I_albedo"][k].tolist() if "I_albedo" in s else None, s["r_BN_N"][k],
                  s["gmst"][k][0],
                  s["I_albedo_var"][k].tolist() if "I_albedo_var" in s else None)
        if not overrides and (every is None or k % every == 0):
            gap = np.abs(core.state.sigma - logged["sigma_BN_est"][k]).max()
            if gap > 1e-12:
                raise ReplayError(f"the replay of {instance} departs from the log at step {k} "
                                  f"(by {gap:.2e} in the MRP)")
        yield k, core


def state_error(core, log, k, css="css", truth="truth", decoded=None):
    """(n,) the filter's error in its own coordinates at step k: attitude (the MRP difference on
    MRPs, the rotation vector in the multiplicative filter), gyro bias, and the photodiodes'
    calibration (bias, scale, the normal's tilts in the filter's parameterisation).
    ``decoded``: a dict in which the truth's and the CSS's signals are kept from call to call
    (decoding a long log's topic takes seconds)."""
    decoded = {} if decoded is None else decoded
    for name in (truth, css):
        if name not in decoded and f"/{name}" in log.topics:
            decoded[name] = log.instance(name)
    tru = decoded[truth]
    state = core.state
    sigma_true = np.asarray(tru["sigma_BN"][k], dtype=float)
    if core.multiplicative:
        att = rotation_vector_between(sigma_true, state.sigma)
    else:
        shadow = -sigma_true / (sigma_true @ sigma_true)
        if np.linalg.norm(state.sigma - shadow) < np.linalg.norm(state.sigma - sigma_true):
            sigma_true = shadow
        att = state.sigma - sigma_true
    parts = [att, state.bias - tru["gyro_bias_true_B"][k]]
    part = core.parts.photodiodes
    if part.size:
        c = decoded[css]
        x = state.extra[part.offset - 6:part.offset - 6 + part.size]
        kk = part.k
        truth_x = [c["bias_true"][k] - part.bias0]
        if part.mode != "bias":
            truth_x.append(c["scale_true"][k] / part.scale0 - 1.0)
        if part.mode == "full":
            n = c["normals_true_B"][k].reshape(kk, 3)
            along = np.sum(n * part.normals0, axis=1)
            truth_x += [np.sum(n * part.t1, axis=1) / along, np.sum(n * part.t2, axis=1) / along]
        parts.append(x - np.concatenate(truth_x))
    return np.concatenate(parts)


def state_blocks(core):
    """{block: slice} of the filter's state: "full", "attitude", "gyro bias" and, when the
    photodiodes are calibrated, "calibration" and its parts "pd bias", "pd scale", "pd tilts"."""
    n = core.state.P.shape[0]
    out = {"full": slice(0, n), "attitude": slice(0, 3), "gyro bias": slice(3, 6)}
    part = core.parts.photodiodes
    if part.size:
        k, start = part.k, part.offset
        out["calibration"] = slice(start, start + part.size)
        for name, size in (("pd bias", k), ("pd scale", k), ("pd tilts", 2 * k)):
            if start + size <= part.offset + part.size:
                out[name] = slice(start, start + size)
            start += size
    return out


def nees_series(log, instance="filter", every=60, blocks=False, overrides=None):
    """(times (m,), nees (m,)) of the full state along the replayed filter, every ``every``
    steps (its dimension: core.state.P.shape[0]); with ``blocks``, (times, {block: (m,)},
    {block: dimension}) of each block of :func:`state_blocks` on its own marginal covariance.
    ``overrides``: the filter's parameters changed (:func:`replay_filter`)."""
    times, nees = [], {}
    t = log.instance(instance)["time"]
    decoded, parts = {}, None
    for k, core in replay_filter(log, instance, every=every, overrides=overrides):
        if k % every:
            continue
        e = state_error(core, log, k, decoded=decoded)
        P = core.state.P
        parts = parts or (state_blocks(core) if blocks else {"full": slice(0, P.shape[0])})
        for name, s in parts.items():
            nees.setdefault(name, []).append(float(e[s] @ np.linalg.solve(P[s, s], e[s])))
        times.append(float(t[k]))
    if not blocks:
        return np.array(times), np.array(nees.get("full", []))
    return (np.array(times), {name: np.array(v) for name, v in nees.items()},
            {name: s.stop - s.start for name, s in (parts or {}).items()})
