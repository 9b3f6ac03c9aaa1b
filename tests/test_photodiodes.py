"""The per-photodiode CSS path: the physical photodiode (clipped, saturating), the one
cosine-and-FOV kernel, the sun fit from the currents, the filter's photodiode rows and the AR
estimator on each photodiode. Function by function against independent derivations."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from fmus.common import attitude as att
from fmus.common.errors import ConfigError
from fmus.css_albedo.constellation import Constellation, in_field_of_view
from fmus.css_albedo.core import CssAlbedoCore
from fmus.estimators import attitude_filter as af
from fmus.estimators.ar import PhotodiodeAlbedoCore, clipped_gaussian
from fmus.estimators.css_model import SunFromCurrents, direct_currents

C = Constellation.default()
R_SC = [7.1e6, 0.0, 0.0]
R_SUN = [1.496e11, 0.0, 0.0]


def _unit(rng):
    v = rng.standard_normal(3)
    return v / np.linalg.norm(v)


def test_currents_are_clipped_at_zero_and_saturate():
    core = CssAlbedoCore(C, None, noise_std=0.05, seed=3, i_sat_A=0.8)
    low = high = 0
    for k in range(200):
        out = core.evaluate(R_SC, R_SUN, [0.1 * math.sin(k), 0.2, 0.3 * math.cos(k)], 1.0, 0.0)
        I = np.array(out["I"])
        low += int(np.sum(I == 0.0))
        high += int(np.sum(I == 0.8))
        assert I.min() >= 0.0 and I.max() <= 0.8, (I.min(), I.max())
        assert np.allclose(out["y_css_B"], I @ C.normals_B)       # Eq. 25 of the clipped currents
    assert low > 100 and high > 10, (low, high)        # both limits are reached, not assumed
    unclipped = CssAlbedoCore(C, None, noise_std=0.05, seed=3, clip=False)
    values = [min(unclipped.evaluate(R_SC, R_SUN, [0.1, 0.2, 0.3], 1.0, 0.0)["I"])
              for _ in range(20)]
    assert min(values) < 0.0, values
    with pytest.raises(ConfigError, match="i_sat_A=-1"):
        CssAlbedoCore(C, None, i_sat_A=-1.0)


def test_one_kernel_the_vector_and_the_photodiode_models_agree():
    rng = np.random.default_rng(7)
    for _ in range(500):
        s = _unit(rng)
        per = np.array(direct_currents(C, s.tolist(), 0.9))
        assert np.allclose(per, C.direct(s, 0.9), atol=1e-15)
        c = C.normals_B @ s
        assert np.array_equal(in_field_of_view(c, C.cos_fov),
                              [bool(in_field_of_view(float(x), float(f))) for x, f in
                               zip(c, C.cos_fov)])


def test_sun_fit_is_exact_without_noise_and_near_a_general_minimiser_with_noise():
    fit = SunFromCurrents(C)
    rng = np.random.default_rng(11)
    w = [1.0 / 0.02 ** 2] * len(C)
    errors, reference, nees = [], [], []
    for trial in range(200):
        s = _unit(rng)
        clean = direct_currents(C, s.tolist(), 1.0)
        got = fit(clean, w, 1.0)[0]
        assert math.degrees(math.acos(min(1.0, float(np.dot(got, s))))) < 0.01
        noisy = np.maximum(np.array(clean) + 0.02 * rng.standard_normal(len(C)), 0.0)
        est, (t1, t2), P_t = fit(noisy.tolist(), w, 1.0)
        errors.append(math.degrees(math.acos(min(1.0, float(np.dot(est, s))))))
        d = np.array([np.dot(s - est, t1), np.dot(s - est, t2)])
        nees.append(float(d @ np.linalg.solve(P_t, d)))

        def unit(angles):
            return np.array([math.cos(angles[0]) * math.cos(angles[1]),
                             math.sin(angles[0]) * math.cos(angles[1]), math.sin(angles[1])])

        def cost(angles):      # the same least-squares cost, full model
            h = np.array(direct_currents(C, unit(angles).tolist(), 1.0))
            return float(np.sum((noisy - h) ** 2))
        # a general minimiser started at the truth: an optimistic reference
        best = minimize(cost, [math.atan2(s[1], s[0]), math.asin(s[2])], method="Nelder-Mead",
                        options={"xatol": 1e-7, "fatol": 1e-10}).x
        reference.append(math.degrees(math.acos(min(1.0, float(np.dot(unit(best), s))))))
    assert np.mean(errors) < 1.6, np.mean(errors)             # 1.3 deg expected at 2 % noise
    assert np.mean(errors) < np.mean(reference) + 0.1, (np.mean(errors), np.mean(reference))
    assert 1.5 < np.mean(nees) < 2.6, np.mean(nees)           # chi-square with 2 dof: mean 2


def _h(sigma, s_N, factor, i):
    s_B = att.mrp_to_dcm(sigma) @ np.asarray(s_N)
    c = float(C.normals_B[i] @ s_B)
    return factor * C.i_max[i] * c if in_field_of_view(c, C.cos_fov[i]) else 0.0


def test_photodiode_rows_match_finite_differences_and_skip_nan_and_edges():
    """The Photodiodes model the filter's update calls: a NaN current is left out, a photodiode
    whose field-of-view edge is within 3 sigma of the predicted sun (here 2 deg) too; the
    innovation is the current less the removed albedo less the cosine law, the rows (given the
    propagator's gain, on the MRP) central differences of it."""
    from fmus.estimators.measurements import Photodiodes, Sample
    from fmus.estimators.parts import FilterState, NominalPhotodiodes
    from fmus.estimators.propagation import AdditiveMrp
    model = Photodiodes(6, C, NominalPhotodiodes(C), 0.02, 1.0, 16.2)
    margin = math.radians(2.0)
    rng = np.random.default_rng(5)
    for _ in range(30):
        sigma = tuple((0.4 * rng.standard_normal(3)).tolist())
        s_N = tuple(_unit(rng).tolist())
        state = FilterState(6)
        state.sigma = np.array(sigma)
        G = np.array(AdditiveMrp.gain(sigma))
        # an isotropic angle uncertainty of (margin / 3) / sqrt(2) per axis: 3 sigma of the sun
        # direction across the sun line = margin
        P_theta = np.eye(3) * (margin / 3.0) ** 2 / 2.0
        Gi = np.linalg.inv(G)
        state.P = np.eye(6) * 1e-6
        state.P[:3, :3] = Gi @ P_theta @ Gi.T
        sample = Sample()
        sample.s_N, sample.factor = s_N, 0.97
        currents = np.array([_h(sigma, s_N, 0.97, i) + 0.01 for i in range(len(C))])
        currents[3] = float("nan")
        sample.currents, sample.removed = currents, np.full(len(C), 0.002)
        out = model.rows(state, sample, AdditiveMrp.gain(sigma))
        if out is None:
            continue
        e, H, R, used = out
        assert 3 not in used
        H_sigma = H[:, :3]                    # given G, the rows are on the MRP
        for j, i in enumerate(used):
            c = float(C.normals_B[i] @ (att.mrp_to_dcm(sigma) @ np.asarray(s_N)))
            assert c >= math.cos(C.fov[i] - margin) - 1e-9            # not at the edge
            assert e[j] == pytest.approx(currents[i] - 0.002 - _h(sigma, s_N, 0.97, i))
            step = 1e-7
            fd = [(_h(np.add(sigma, step * np.eye(3)[a]), s_N, 0.97, i)
                   - _h(np.subtract(sigma, step * np.eye(3)[a]), s_N, 0.97, i)) / (2 * step)
                  for a in range(3)]
            assert np.allclose(H_sigma[j], fd, atol=1e-6), (H_sigma[j], fd)
        lit = [i for i in range(len(C)) if i != 3 and _h(sigma, s_N, 0.97, i) > 0.0 and
               math.cos(C.fov[i] - margin) <= float(C.normals_B[i] @ (att.mrp_to_dcm(sigma)
                                                                       @ np.asarray(s_N)))]
        assert sorted(used.tolist()) == lit, (used, lit)


def test_clipped_gaussian_matches_sampling():
    rng = np.random.default_rng(2)
    for mu in (-0.04, -0.01, 0.0, 0.01, 0.05, 0.3):
        x = np.maximum(mu + 0.02 * rng.standard_normal(400_000), 0.0)
        mean, var, slope = clipped_gaussian(mu, 0.02)
        assert mean == pytest.approx(x.mean(), abs=1e-4), (mu, mean, x.mean())
        assert var == pytest.approx(x.var(), rel=0.02, abs=1e-7), (mu, var, x.var())
        up, down = clipped_gaussian(mu + 1e-6, 0.02)[0], clipped_gaussian(mu - 1e-6, 0.02)[0]
        assert slope == pytest.approx((up - down) / 2e-6, rel=1e-5)


def test_filter_skips_a_nan_photodiode_and_counts_it():
    flt = af.AttitudeFilterCore(C, seed=1, init_error_deg=0.5)
    sigma, s_N, B_N = [0.1, 0.2, 0.3], [0.6, 0.7, 0.38], [1e-5, 2e-5, 3e-5]
    s_N = (np.array(s_N) / np.linalg.norm(s_N)).tolist()
    flt.start(sigma, [0.0, 0.0, 0.0])
    I = [_h(sigma, s_N, 1.0, i) for i in range(len(C))]
    lit = [i for i in range(len(C)) if I[i] > 0.6]
    I[lit[0]] = float("nan")
    B = att.mrp_to_dcm(sigma) @ np.array(B_N)
    out = flt.step(1.0, [0.0] * 3, [0.0] * 3, B.tolist(), s_N, B_N, 1.0, 1.496e11,
                   currents=I, albedo_currents=[0.0] * len(C))
    assert out["css_skipped"] == [1.0] and out["css_used"][0] >= 3, out
    assert out["skipped"] == [0.0]


def test_filter_settings_for_the_photodiode_path_are_checked():
    with pytest.raises(ConfigError, match="css_measurement='sum': choose one of photodiodes, vector"):
        af.AttitudeFilterCore(C, css_measurement="sum")
    with pytest.raises(ConfigError, match="needs two vector sensors"):
        af.AttitudeFilterCore(C, method="svd", sensors="tam")
    af.AttitudeFilterCore(C, sensors="tam")


def test_ar_per_photodiode_learns_a_dark_photodiodes_albedo_and_holds_on_nan():
    """A photodiode the sun never reaches reads max(0, a(t) + noise): the estimate follows a(t)
    (a slow ramp) better than the readings, and a NaN reading is skipped and counted."""
    rng = np.random.default_rng(4)
    core = PhotodiodeAlbedoCore(C, noise_std=0.02)
    s_N = [1.0, 0.0, 0.0]
    dark = [i for i in range(len(C)) if C.normals_B[i] @ np.array(s_N) < -0.6]
    errors, raw = [], []
    for k in range(600):
        a = 0.03 + 0.02 * math.sin(2 * math.pi * k / 300.0)
        I = np.array(direct_currents(C, s_N, 1.0)) + 0.02 * rng.standard_normal(len(C))
        I[dark] += a
        I = np.maximum(I, 0.0)
        values = I.tolist()
        if k == 300:
            values[dark[0]] = float("nan")
        out = core.step(values, [0.0] * 3, s_N, 1.0, 1.496e11, [7.1e6, 0.0, 0.0])
        if k > 100:
            errors.append(out["I_albedo_est"][dark[1]] - a)
            raw.append(I[dark[1]] - a)
    assert out["skipped"] == [1.0]
    assert out["albedo_visible"] == [1.0]          # the sunlit ground below, reported
    night = core.step(values, [0.0] * 3, s_N, 1.0, 1.496e11, [-7.1e6, 0.0, 0.0])
    assert night["albedo_visible"] == [0.0] and night["I_albedo_est"] == [0.0] * len(C)
    rms, rms_raw = np.sqrt(np.mean(np.square(errors))), np.sqrt(np.mean(np.square(raw)))
    assert rms < 0.5 * rms_raw, (rms, rms_raw)      # at least twice better than the readings


def test_calibrated_ar_leaves_a_photodiode_uncorrected_within_its_normals_sigma_of_the_edge():
    """With a calibration the AR corrects the photodiodes it predicts dark. One whose estimated
    normal puts the sun 0.3 deg outside its field of view, while its true normal (0.6 deg
    away) puts it 0.3 deg inside, reads about k g cos(fov) = 0.5 A: with the normals' 1-sigma
    (0.5 deg, so a 1.5-deg margin) it is left uncorrected and its estimate stays the albedo;
    with the normals taken as exact it is corrected as dark and the direct current becomes
    its albedo estimate (the defect this margin removes)."""
    j = 5
    n = C.normals_B[j]
    u = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    fov = float(C.fov[j])

    def toward(angle):                       # n turned by ``angle`` [rad] toward u
        return math.cos(angle) * n + math.sin(angle) * u

    far, s_N = toward(fov + math.radians(5.0)), toward(fov + math.radians(0.3))   # B = N
    n_true = toward(math.radians(0.6))
    assert math.degrees(math.acos(n_true @ s_N)) == pytest.approx(math.degrees(fov) - 0.3)
    r_N = (7.1e6 * s_N).tolist()             # over the sub-solar point: sunlit ground in view
    before_edge = np.array(direct_currents(C, far.tolist(), 1.0))
    at_edge = np.array(direct_currents(C, s_N.tolist(), 1.0))
    assert before_edge[j] == at_edge[j] == 0.0    # the file's normal: predicted dark
    albedo = 0.02 * (before_edge == 0.0)     # 0.02 A on the dark photodiodes
    lit = at_edge + albedo
    lit[j] += float(C.i_max[j] * C.scale[j] * (n_true @ s_N))   # the truth: lit, about 0.5 A
    assert lit[j] > 0.45, lit[j]
    out = {}
    for label, std in (("with sigma", np.full(len(C), math.radians(0.5))), ("exact", None)):
        core = PhotodiodeAlbedoCore(C, noise_std=0.02)
        core.calibrate(C.scale, C.bias, C.normals_B, std)
        for k in range(20):                  # the sun 5 deg outside: dark and corrected
            core.step((before_edge + albedo).tolist(), [0.0] * 3, far.tolist(), 1.0, 1.496e11,
                      r_N)
        before = core.values["I_albedo_est"][j]
        values = core.step(lit.tolist(), [0.0] * 3, s_N.tolist(), 1.0, 1.496e11, r_N)
        out[label] = (before, values["I_albedo_est"][j], values["updated"][0])
    (b0, a0, u0), (b1, a1, u1) = out["with sigma"], out["exact"]
    assert abs(b0 - 0.02) < 0.005 and b0 == b1, out     # the same past: the same estimate
    assert abs(a0 - b0) < 0.002, out         # held at the edge: predicted, not corrected
    assert a1 - b1 > 0.05, out               # corrected as dark: the direct current taken in
    assert u1 > u0, out                      # the margins only leave photodiodes out


def test_calibrated_ar_corrects_the_lit_photodiodes_only_with_the_calibrations_sigmas():
    """A calibrated AR given the calibration's 1-sigmas of scale and bias corrects the sun-lit
    photodiodes too, their R counting the calibration's error, and follows the albedo they see;
    given none it corrects only the dark ones (a lit one's estimate stays at its start, 0); a
    less certain calibration weighs the lit readings less (a larger posterior variance)."""
    rng = np.random.default_rng(11)
    s_N, r_N = np.array([0.6, 0.48, 0.64]), [7.1e6 * 0.6, 7.1e6 * 0.48, 7.1e6 * 0.64]
    direct = np.array(direct_currents(C, s_N.tolist(), 1.0))
    cosine = C.normals_B @ s_N
    lit = np.flatnonzero((direct > 0.0) & (cosine > C.cos_fov + 0.05))   # away from the edge
    assert lit.size >= 3, lit
    k = len(C)
    cores = {}
    for label, scale_std, bias_std in (("certain", 1e-4, 1e-4), ("uncertain", 0.05, 1e-4),
                                       ("no sigmas", None, None)):
        core = PhotodiodeAlbedoCore(C, noise_std=0.02)
        std = lambda v: None if v is None else np.full(k, v)
        core.calibrate(C.scale, C.bias, C.normals_B, np.full(k, 1e-4), std(scale_std),
                       std(bias_std))
        cores[label] = core
    late = {label: [] for label in cores}
    for step in range(300):
        I = np.maximum(direct + 0.03 + 0.02 * rng.standard_normal(k), 0.0).tolist()
        out = {label: core.step(I, [0.0] * 3, s_N.tolist(), 1.0, 1.496e11, r_N)
               for label, core in cores.items()}
        for label, v in out.items():
            if step >= 150:
                late[label].append(np.array(v["I_albedo_est"])[lit])
    est = {label: np.mean(v, axis=0) for label, v in late.items()}     # the last 150 steps
    var = {label: np.array(v["I_albedo_var"])[lit] for label, v in out.items()}
    assert np.all(np.abs(est["certain"] - 0.03) < 0.01), est
    assert np.all(est["no sigmas"] == 0.0), est                  # never corrected
    assert out["certain"]["updated"][0] > out["no sigmas"]["updated"][0], out
    assert np.all(var["uncertain"] > 1.5 * var["certain"]), var


def test_ar_prediction_is_made_before_the_reading_it_is_used_with():
    """I_albedo_pred is the AR's estimate before this step's reading: two estimators that saw
    the same readings up to the step before predict the same, whatever this step reads, while
    their corrected estimates differ; the prediction is never negative, its variance is at least
    the posterior's, and a new pass starts from no prediction and the prior's variance."""
    rng = np.random.default_rng(7)
    s_N, r_N = [1.0, 0.0, 0.0], [7.1e6, 0.0, 0.0]
    dark = [i for i in range(len(C)) if C.normals_B[i] @ np.array(s_N) < -0.6]
    cores = [PhotodiodeAlbedoCore(C, noise_std=0.02) for _ in range(2)]
    first = cores[0].step([0.0] * len(C), [0.0] * 3, s_N, 1.0, 1.496e11, r_N)
    assert first["I_albedo_pred"] == [0.0] * len(C)
    assert np.all(np.array(first["I_albedo_pred_var"]) > 0.0)
    cores[1].step([0.0] * len(C), [0.0] * 3, s_N, 1.0, 1.496e11, r_N)
    for k in range(200):
        I = np.array(direct_currents(C, s_N, 1.0)) + 0.02 * rng.standard_normal(len(C))
        I[dark] += 0.04
        I = np.maximum(I, 0.0)
        outs = [core.step(I.tolist(), [0.0] * 3, s_N, 1.0, 1.496e11, r_N) for core in cores]
    before = [np.array(core.values["I_albedo_est"]) for core in cores]
    I = np.maximum(np.array(direct_currents(C, s_N, 1.0)), 0.0)
    low, high = I.copy(), I.copy()
    low[dark] += 0.0
    high[dark] += 0.09
    a = cores[0].step(low.tolist(), [0.0] * 3, s_N, 1.0, 1.496e11, r_N)
    b = cores[1].step(high.tolist(), [0.0] * 3, s_N, 1.0, 1.496e11, r_N)
    assert np.array_equal(before[0], before[1])
    assert a["I_albedo_pred"] == b["I_albedo_pred"]
    assert a["I_albedo_pred_var"] == b["I_albedo_pred_var"]
    est_a, est_b = np.array(a["I_albedo_est"])[dark], np.array(b["I_albedo_est"])[dark]
    assert np.all(est_b > est_a), (est_a, est_b)           # the reading moves the estimate only
    pred = np.array(a["I_albedo_pred"])
    assert pred.min() >= 0.0 and abs(pred[dark].mean() - 0.04) < 0.01, pred[dark]
    assert np.all(np.array(a["I_albedo_pred_var"]) >= np.array(a["I_albedo_var"]) - 1e-18)
