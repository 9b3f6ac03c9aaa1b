"""Real photodiodes: the truth's calibration errors (CssAlbedo) and the filter that calibrates
them in flight, part by part, then as a whole without albedo (the co-simulation with it:
tests/test_paper_scenarios.py)."""

import math

import numpy as np
import pytest

from fmus.common import attitude as att
from fmus.common.errors import ConfigError
from fmus.css_albedo.constellation import Constellation, tangent_basis, tilted
from fmus.css_albedo.core import CssAlbedoCore
from fmus.css_albedo.maps import AlbedoMap
from fmus.estimators import attitude_filter as af
from fmus.estimators.calibration import CalibratedPhotodiodes
from fmus.estimators.measurements import Photodiodes, Sample
from fmus.estimators.parts import FilterState, Layout

C = Constellation.default()
R_SC, R_SUN = [7.1e6, 0.0, 0.0], [1.496e11, 0.0, 0.0]


def test_the_tangent_axes_are_orthonormal_and_a_tilt_is_a_rotation():
    t1, t2 = tangent_basis(C.normals_B)
    for a, b in ((t1, t2), (t1, C.normals_B), (t2, C.normals_B)):
        assert np.abs(np.sum(a * b, axis=1)).max() < 1e-15
    assert np.allclose(np.linalg.norm(t1, axis=1), 1.0) and np.allclose(np.linalg.norm(t2, axis=1), 1.0)
    angles = np.radians(np.random.default_rng(1).normal(0.0, 2.0, (len(C), 2)))
    n = tilted(C.normals_B, angles)
    expected = np.degrees(np.hypot(angles[:, 0], angles[:, 1]))
    got = np.degrees(np.arccos(np.clip(np.sum(n * C.normals_B, axis=1), -1, 1)))
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0) and np.allclose(got, expected, atol=1e-9)


def test_no_calibration_error_is_the_same_core_bit_for_bit():
    amap = AlbedoMap.lookup_table("clear", 3)
    plain = CssAlbedoCore(C, amap, noise_std=0.02, seed=4)
    zero = CssAlbedoCore(C, amap, noise_std=0.02, seed=4, scale_error_std=0.0,
                         misalignment_std_deg=0.0, bias_std_A=0.0)
    for k in range(20):
        sigma = [0.1 * math.sin(k), 0.2, 0.3]
        a = plain.evaluate(R_SC, R_SUN, sigma, 1.0, 0.1 * k)
        b = zero.evaluate(R_SC, R_SUN, sigma, 1.0, 0.1 * k)
        assert a["I"] == b["I"] and a["I_albedo"] == b["I_albedo"]
    assert zero.values["scale_true"] == C.scale.tolist()
    assert zero.values["normals_true_B"] == C.normals_B.ravel().tolist()


def test_calibration_errors_are_drawn_from_the_seed_with_their_stated_spread():
    scales, biases, tilts = [], [], []
    for seed in range(40):
        core = CssAlbedoCore(C, None, noise_std=0.02, seed=seed, scale_error_std=0.03,
                             misalignment_std_deg=1.0, bias_std_A=0.005)
        scales.append(core.scale_true - 1.0)
        biases.append(core.bias_true)
        tilts.append(np.degrees(np.arccos(np.clip(np.sum(core.normals_true * C.normals_B,
                                                         axis=1), -1, 1))))
    again = CssAlbedoCore(C, None, seed=39, scale_error_std=0.03, misalignment_std_deg=1.0,
                          bias_std_A=0.005)
    assert np.array_equal(again.scale_true, core.scale_true)                 # same seed
    assert np.std(scales) == pytest.approx(0.03, rel=0.06)
    assert np.std(biases) == pytest.approx(0.005, rel=0.06)
    assert math.sqrt(np.mean(np.square(tilts))) == pytest.approx(1.0, rel=0.06)
    # the noise is its own stream: a dark photodiode reads the same noise with or without them
    plain = CssAlbedoCore(C, None, noise_std=0.02, seed=7)
    bias_only = CssAlbedoCore(C, None, noise_std=0.02, seed=7, bias_std_A=0.005)
    a = np.array(plain.evaluate(R_SC, R_SUN, [0, 0, 0], 0.0, 0.0)["I"])
    b = np.array(bias_only.evaluate(R_SC, R_SUN, [0, 0, 0], 0.0, 0.0)["I"])
    both = (a > 0) & (b > 0)
    assert np.allclose((b - a)[both], bias_only.bias_true[both], atol=1e-15)


def _calibrated_state(mode, gen):
    layout = Layout()
    part = layout.add(CalibratedPhotodiodes(C, mode, 0.005, 0.03, 1.0))
    state = FilterState(layout.size)
    state.sigma = att.random_mrp(gen) * 0.9
    state.extra = gen.standard_normal(part.size) * part.std0
    state.P = np.eye(layout.size) * 1e-10
    return part, state


@pytest.mark.parametrize("mode", ["bias", "bias_scale", "full"])
@pytest.mark.parametrize("sunlit", [True, False], ids=["sunlit", "eclipse"])
def test_calibrated_photodiode_rows_against_central_differences(mode, sunlit):
    """Lit and dark rows, attitude and calibration columns, against central differences of the
    model's own innovations (the rows chosen do not change under these small steps)."""
    gen = np.random.default_rng(11)
    part, state = _calibrated_state(mode, gen)
    model = Photodiodes(state.P.shape[0], C, part, 0.02, 0.61, 6.2)
    sample = Sample()
    sample.s_N, sample.factor = (0.6, 0.0, 0.8), 0.95 if sunlit else 0.0
    s_B = att.mrp_to_dcm(state.sigma) @ np.array(sample.s_N)
    sample.currents = np.maximum(C.direct(s_B, 0.95) + 0.01, 0.0)
    sample.removed = np.full(len(C), 0.004)
    e, H, R, idx = model.rows(state, sample)
    assert idx.size == (len(C) if not sunlit else idx.size) and np.all(R > 0)
    n = state.P.shape[0]
    step = 1e-7
    for j in list(range(3)) + list(range(6, n)):
        d = np.zeros(n)
        d[j] = step
        up, down = model.rows(state.turned(d), sample), model.rows(state.turned(-d), sample)
        assert np.array_equal(up[3], idx) and np.array_equal(down[3], idx)
        numeric = -(up[0] - down[0]) / (2 * step)
        assert np.allclose(H[:, j], numeric, atol=1e-6), (j, H[:, j], numeric)


def test_calibration_needs_the_photodiode_path_of_an_ekf():
    for kwargs in (dict(css_measurement="vector"), dict(method="svd"), dict(sensors="tam")):
        with pytest.raises(ConfigError, match="calibrate='full' calibrates each photodiode"):
            af.AttitudeFilterCore(C, calibrate="full", **kwargs)
    with pytest.raises(ConfigError, match="calibrate='some': choose one of none, bias"):
        af.AttitudeFilterCore(C, calibrate="some")


def test_the_filter_calibrates_the_photodiodes_without_albedo():
    """Gyro, magnetometer and photodiodes with 3 %, 1 deg, 5 mA errors (no albedo), 2000 s:
    the calibration's RMS errors well below the errors drawn, and inside the filter's own
    1-sigma (measured 0.16 %, 0.80 mA, 0.16 deg against sigmas 0.15 %, 0.60 mA, 0.18 deg)."""
    from fmus.orbit_env import AttitudeTruthCore, OrbitEnvironmentCore
    env = OrbitEnvironmentCore("2018-06-01T00:00:00Z")
    truth = AttitudeTruthCore(seed=1, random_attitude_0=True)
    css = CssAlbedoCore(C, None, noise_std=0.02, seed=1001, scale_error_std=0.03,
                        misalignment_std_deg=1.0, bias_std_A=0.005)
    flt = af.AttitudeFilterCore(C, seed=2001, calibrate="full")
    e = env.evaluate(0.0)
    tv = truth.sample(e["B_N"])
    flt.start(tv["sigma_BN"], tv["omega_meas_B"])
    for k in range(1, 2001):
        e = env.evaluate(float(k))
        tv = dict(truth.step(1.0, e["B_N"]))
        cv = css.evaluate(e["r_BN_N"], e["r_SN_N"], tv["sigma_BN"], e["shadow"][0], e["gmst"][0])
        out = flt.step(1.0, tv["omega_meas_B"], cv["y_css_B"], tv["B_meas_B"], e["sHat_N"],
                       e["B_N"], e["shadow"][0], e["sun_distance"][0], currents=cv["I"],
                       albedo_currents=[0.0] * len(C))
    scale = np.sqrt(np.mean(np.square(np.array(out["css_scale_est"]) - css.scale_true)))
    bias = np.sqrt(np.mean(np.square(np.array(out["css_bias_est"]) - css.bias_true)))
    n_est = np.array(out["css_normals_est_B"]).reshape(-1, 3)
    normal = np.degrees(np.sqrt(np.mean(np.arccos(np.clip(np.sum(n_est * css.normals_true,
                                                                 axis=1), -1, 1)) ** 2)))
    assert scale < 0.005 and bias < 0.0015 and normal < 0.3, (scale, bias, normal)
    assert scale < 2 * np.sqrt(np.mean(np.square(out["css_scale_std"])))
    assert bias < 2 * np.sqrt(np.mean(np.square(out["css_bias_std"])))


def test_a_calibrating_run_replays_and_its_nees_splits_by_block(tmp_path, monkeypatch):
    """paper-attitude-miscal (calibrate = full) for 40 s through the co-simulation, its logs kept:
    the rows of one scenario with different parameters keep a log each; the replay of the
    filter gives the logged estimates at every step; the full state's NEES is the same with and
    without the split, and the blocks are the attitude, the gyro bias and the 96 calibration
    states (24 biases, 24 scales, 48 tilts)."""
    from conftest import ALBEDO_DATA
    from cosim.analysis.replay import nees_series, replay_filter
    from cosim.analysis.tables import _run, miscal_scenario

    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    logs = {}
    for mode in ("none", "full"):
        sc = miscal_scenario("miscal", seed=1, stop_time=40.0, calibrate=mode)
        logs[mode] = _run(f"{sc.name}-{mode}", 1, [], keep_dir=str(tmp_path), scenario=sc)
    kept = sorted(p.name for p in tmp_path.glob("*.mcap"))
    assert len(kept) == 2 and kept[0].startswith("paper-attitude-miscal-full_seed1_"), kept
    log = logs["full"]
    steps = [k for k, _ in replay_filter(log, every=1)]           # ReplayError if it departs
    assert steps[-1] == len(log.instance("filter")["time"]) - 1
    t, full = nees_series(log, every=10)
    tb, blocks, dims = nees_series(log, every=10, blocks=True)
    assert np.array_equal(t, tb) and np.allclose(blocks["full"], full, rtol=1e-12), (full,
                                                                                     blocks)
    assert dims == {"full": 102, "attitude": 3, "gyro bias": 3, "calibration": 96,
                    "pd bias": 24, "pd scale": 24, "pd tilts": 48}, dims
    assert np.all(np.isfinite(full)) and np.all(full > 0.0), full
    # a filter parameter changed: replayed open loop (not the logged filter, so not checked),
    # here without the gyro bias's random walk, whose covariance then grows less
    last = {}
    for label, overrides in (("logged", None), ("no random walk", {"bias_rw_std": 0.0})):
        for k, core in replay_filter(log, every=1, overrides=overrides):
            pass
        last[label] = core.state.P.diagonal()[3:6].copy()
    assert np.all(last["no random walk"] < last["logged"]), last
    with pytest.raises(ValueError, match="'bias_rw': not a filter parameter"):
        next(replay_filter(log, overrides={"bias_rw": 0.0}))


def test_dark_readings_estimate_a_bias_without_bias_and_as_sure_as_they_say():
    """What the eclipse gives the calibrating filter: readings max(0, b + e) of a bias
    b ~ N(0, 5 mA) under 20 mA noise, through the dark rows' update (the clipped Gaussian's
    mean, slope Phi and variance), 2000 seeded trials of 3000 readings: the mean error is
    within 4 standard errors of 0 and the NEES within 10 % of 1 (measured with 4000 x 6000:
    +0.004 mA against a standard error of 0.005, NEES 1.03)."""
    from fmus.estimators.readings import clipped_gaussian
    rng = np.random.default_rng(7)
    trials, sig = 2000, 0.02
    b_true = 0.005 * rng.standard_normal(trials)
    b, P = np.zeros(trials), np.full(trials, 0.005 ** 2)
    for _ in range(3000):
        y = np.maximum(0.0, b_true + sig * rng.standard_normal(trials))
        mean, var, slope = clipped_gaussian(b, sig)
        K = P * slope / (slope * slope * P + var)
        b += K * (y - mean)
        P *= 1.0 - K * slope
    err = b - b_true
    nees = float(np.mean(err * err / P))
    assert abs(err.mean()) < 4 * err.std() / math.sqrt(trials), (err.mean(), err.std())
    assert 0.9 < nees < 1.1, nees


def test_the_calibrating_filter_removes_the_ars_prediction_not_its_corrected_estimate():
    """In the ar-miscal scenario the filter estimates the photodiodes' bias from the readings the
    AR has just corrected its estimate with; it takes the AR's prediction (made before them), and
    the AR takes the filter's calibration (docs/photodiodes.md); paper-attitude-ar is as it was."""
    from cosim.analysis.tables import miscal_scenario
    texts = {str(c).replace(" ", "") for c in miscal_scenario("ar-miscal", seed=1).connections}
    assert "ar.I_albedo_pred->filter.I_albedo" in texts, sorted(texts)
    assert "ar.I_albedo_est->filter.I_albedo" not in texts, sorted(texts)
    assert "filter.css_bias_est->ar.css_bias" in texts, sorted(texts)
    assert "filter.css_normal_std->ar.css_normal_std" in texts, sorted(texts)
    plain = {str(c).replace(" ", "") for c in miscal_scenario("ar-perfect", seed=1).connections}
    assert "ar.I_albedo_est->filter.I_albedo" in plain, sorted(plain)
