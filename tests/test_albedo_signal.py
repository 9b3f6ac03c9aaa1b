"""The albedo as a signal: the onboard albedo model and its attitude Jacobian (function by function,
against finite differences and against the independent albedo integral of the CSS model), the
filter's measurement with the albedo in it, and the CSS-only EKF through the co-simulation against
the same filter without the albedo in its model."""

import math
import os

import numpy as np
import pytest

from fmus.common.attitude import mrp_to_dcm
from fmus.common.constants import AU, R_EARTH_MEAN
from fmus.common.earth import dcm_EN
from fmus.common.errors import ConfigError
from fmus.css_albedo.constellation import Constellation
from fmus.css_albedo.maps import AlbedoMap
from fmus.estimators import attitude_filter as af
from fmus.estimators.onboard_albedo import (OnboardAlbedo, OnboardAlbedoError, albedo_rows,
                                            onboard_map)

from conftest import ALBEDO_DATA

C = Constellation.default()
SUN = AU * np.array([1.0, 0.0, 0.0])
R_ORBIT = R_EARTH_MEAN + 730e3


def _position(rng, sun_angle_deg):
    """A spacecraft position 730 km up whose direction is ``sun_angle_deg`` from the sun."""
    a = math.radians(sun_angle_deg)
    phi = rng.uniform(0.0, 2.0 * math.pi)
    return R_ORBIT * np.array([math.cos(a), math.sin(a) * math.cos(phi),
                               math.sin(a) * math.sin(phi)])


def _attitude(rng):
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    return axis * math.tan(rng.uniform(0.0, math.pi) / 4.0)


@pytest.mark.parametrize("sun_angle_deg", [20.0, 60.0, 95.0, 108.0],
                         ids=["day", "day-oblique", "terminator", "beyond-terminator"])
def test_albedo_jacobian_matches_finite_differences_to_one_percent(sun_angle_deg):
    """d I_alb / d sigma from the cell sums against central differences of the onboard albedo
    integral, on random attitudes, from the day side to beyond the terminator (where only a rim
    of sunlit ground is seen)."""
    model = OnboardAlbedo(C, onboard_map("lookup", 3.0))
    rng = np.random.default_rng(int(sun_angle_deg))
    checked = 0
    for _ in range(12):
        r, sigma, gmst = _position(rng, sun_angle_deg), _attitude(rng), rng.uniform(0.0, 6.0)
        I, W = model.currents(sigma, r, SUN, gmst)
        if I.max() < 1e-6:
            continue
        J = albedo_rows(C.normals_B, W, af._rotation_gain(*sigma))
        h = 1e-6
        fd = np.empty_like(J)
        for j in range(3):
            d = np.zeros(3)
            d[j] = h
            fd[:, j] = (model.currents(sigma + d, r, SUN, gmst, False)[0]
                        - model.currents(sigma - d, r, SUN, gmst, False)[0]) / (2.0 * h)
        err = np.abs(J - fd).max() / np.abs(fd).max()
        assert err < 0.01, (sun_angle_deg, sigma, err)
        checked += 1
    assert checked >= 6, checked


def test_onboard_model_agrees_with_the_independent_albedo_integral():
    """The onboard cell sum (lookup map, 1 deg cells, a 1 deg smooth FOV edge) against the CSS
    model's albedo integral (fmus.css_albedo.integral, its own code) on the same map: within
    0.5 mA on every photodiode; on its default 3 deg grid within 3 mA (what the coarse grid costs)."""
    amap = AlbedoMap.lookup_table("clear", 3)
    integrator = amap.integrator(R_EARTH_MEAN)
    fine = OnboardAlbedo(C, onboard_map("lookup", 1.0), edge_deg=1.0)
    coarse = OnboardAlbedo(C, onboard_map("lookup", 3.0))
    rng = np.random.default_rng(8)
    worst_fine = worst_coarse = 0.0
    for _ in range(10):
        r, sigma, gmst = _position(rng, rng.uniform(0.0, 80.0)), _attitude(rng), rng.uniform(0, 6)
        E, BN = dcm_EN(gmst), mrp_to_dcm(sigma)
        ratio = integrator.ratio(E @ r, E @ SUN, C.normals_B @ (E @ BN.T).T, C.cos_fov)
        truth = C.i_max * ratio * AU * AU / (SUN @ SUN)
        worst_fine = max(worst_fine, np.abs(fine.currents(sigma, r, SUN, gmst, False)[0]
                                            - truth).max())
        worst_coarse = max(worst_coarse, np.abs(coarse.currents(sigma, r, SUN, gmst, False)[0]
                                                - truth).max())
    assert worst_fine < 5e-4, worst_fine
    assert worst_coarse < 3e-3, worst_coarse


def _albedo_model(onboard):
    """The filter's measurement model with the albedo in it, a state with the scale at 1.2."""
    from fmus.estimators.albedo_measurement import PhotodiodesWithAlbedo
    from fmus.estimators.parts import AlbedoScale, FilterState, Layout, NominalPhotodiodes
    layout = Layout()
    photodiodes = layout.add(NominalPhotodiodes(C))
    scale = layout.add(AlbedoScale(0.3, 0.012))
    state = FilterState(layout.size)
    state.extra[:] = 1.2
    state.P = np.eye(layout.size) * 1e-10
    return PhotodiodesWithAlbedo(layout.size, C, photodiodes, scale, onboard, 0.02, 0.126, 90.4), \
        state


def _albedo_sample(r, s_N, gmst, currents):
    from fmus.estimators.measurements import Sample
    sample = Sample()
    sample.s_N, sample.factor = tuple(s_N), 1.0
    sample.currents = np.asarray(currents, dtype=float)
    sample.geometry = (tuple(r), tuple(SUN), gmst)
    return sample


def test_no_albedo_on_the_night_side_and_the_photodiodes_say_nothing_there():
    """Over the night side the onboard albedo is 0 and the dark photodiodes give no row: the
    attitude information can only come from the sun-lit photodiodes."""
    onboard = OnboardAlbedo(C, onboard_map("lookup", 3.0))
    rng = np.random.default_rng(2)
    r, sigma = _position(rng, 150.0), _attitude(rng)
    I_alb, W = onboard.currents(sigma, r, SUN, 0.4)
    assert np.all(I_alb == 0.0) and np.all(W == 0.0), I_alb
    s_N = (1.0, 0.0, 0.0)
    s_B = mrp_to_dcm(sigma) @ np.array(s_N)
    lit = C.normals_B @ s_B >= C.cos_fov
    currents = [0.8 * c if ok else 0.0 for c, ok in zip(C.normals_B @ s_B, lit)]
    model, state = _albedo_model(onboard)
    state.sigma = np.asarray(sigma)
    e, rows, var, used = model.rows(state, _albedo_sample(r, s_N, 0.4, currents))
    assert set(used.tolist()) == set(np.flatnonzero(lit).tolist()), (used, lit)
    assert np.all(rows[:, model.scale.offset] == 0.0)       # nothing on the scale either


def test_albedo_rows_are_the_derivative_of_the_clipped_reading():
    """The model's analytic rows (rotation and scale) against the central differences of its
    clipped mean (the finite-difference fallback), and its noise as the fallback states it."""
    from fmus.estimators.measurements import MeasurementModel
    onboard = OnboardAlbedo(C, onboard_map("lookup", 3.0))
    rng = np.random.default_rng(5)
    r, sigma, s_N = _position(rng, 30.0), _attitude(rng), (1.0, 0.0, 0.0)
    model, state = _albedo_model(onboard)
    state.sigma = np.asarray(sigma)
    sample = _albedo_sample(r, s_N, 0.2, np.full(len(C), 0.05))
    e, H, R, used = model.rows(state, sample)
    e_fd, H_fd, R_fd, used_fd = MeasurementModel.rows(model, state, sample)
    assert np.array_equal(used, used_fd) and used.size >= 6
    assert np.allclose(e, e_fd, atol=1e-12) and np.allclose(R, R_fd)
    assert np.allclose(H, H_fd, rtol=1e-4, atol=1e-6), np.abs(H - H_fd).max()
    assert np.abs(H[:, model.scale.offset]).max() > 1e-3       # the scale column is there


def test_configuration_errors_name_the_input():
    with pytest.raises(ConfigError, match="albedo_in_model needs method='ekf'"):
        af.AttitudeFilterCore(C, css_measurement="vector",
                              onboard=OnboardAlbedo(C, onboard_map("constant", 10.0)))
    with pytest.raises(ConfigError, match="albedo_iterations=0 must be an integer from 1 to 20"):
        af.AttitudeFilterCore(C, albedo_iterations=0)
    with pytest.raises(ConfigError, match="albedo_in_model=true with sensors='tam'"):
        af.AttitudeFilterCore(C, sensors="tam", onboard=OnboardAlbedo(C, onboard_map("constant",
                                                                                     10.0)))
    with pytest.raises(OnboardAlbedoError, match="onboard_map_file"):
        onboard_map("map")
    with pytest.raises(OnboardAlbedoError, match="onboard_albedo='table'"):
        onboard_map("table")
    with pytest.raises(OnboardAlbedoError, match="onboard_grid_deg"):
        onboard_map("lookup", 0.0)


def _css_only_log(seed, method, with_albedo, scenario="model4"):
    """The log of a CSS-only run of a paper attitude scenario; method None: the scenario's own."""
    from cosim.analysis.tables import _run, attitude_scenario
    sets = ["filter.sensors=css"] + ([f"filter.method={method}"] if method else []) + (
        ["filter.albedo_in_model=true"] if with_albedo else [])
    return _run(f"paper-attitude-{scenario}", seed, sets,
                scenario=attitude_scenario(scenario, seed=seed))


def _css_only(seed, method, with_albedo):
    from cosim.analysis import evaluate
    log = _css_only_log(seed, method, with_albedo)
    e = evaluate.attitude_errors(log, until=1000.0)
    c = evaluate.consistency(log, until=1000.0)
    return e["mean_deg"], e["sun_line_mean_deg"], c["sun_line_inside_3sigma"], c["nees"]


@pytest.fixture(scope="module")
def css_only_runs():
    """CSS-only EKF and MEKF, seeds 1-3, first 1000 s of paper-attitude-model4, with and without
    the albedo in the filter's model: {(method, with_albedo): (3, 3) rows of (mean, about the sun
    line, fraction inside 3 sigma about the sun line)}."""
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    return {(method, with_albedo): np.array([_css_only(seed, method, with_albedo)[:3]
                                             for seed in (1, 2, 3)])
            for method in ("ekf", "mekf") for with_albedo in (False, True)}


@pytest.mark.parametrize("method", ["ekf", "mekf"])
def test_css_only_with_the_albedo_in_its_model_beats_the_same_filter_without(css_only_runs,
                                                                             method):
    """Measured (seeds 1-3, mean / about the sun line): EKF 2.16 / 2.12 against 2.67 / 2.64
    without the albedo in the model, MEKF 1.96 / 1.92 against 2.33 / 2.30. The MEKF meets the
    issue's mean target (<= 2.0 deg); the about-sun-line target (1.5) is out of reach with the
    Table 1 lookup onboard (a bound of 1.76 deg, docs/albedo-signal.md)."""
    without, with_albedo = css_only_runs[method, False], css_only_runs[method, True]
    assert with_albedo[:, 0].mean() < 0.9 * without[:, 0].mean(), (with_albedo, without)
    assert with_albedo[:, 1].mean() < 0.9 * without[:, 1].mean(), (with_albedo, without)
    if method == "mekf":
        assert with_albedo[:, 0].mean() <= 2.0, with_albedo          # the target


def test_both_filters_keep_the_error_about_the_sun_line_inside_their_3_sigma(css_only_runs):
    """The EKF on MRPs and the multiplicative EKF, with and without the albedo in the model: the
    about-sun-line error inside 3 sigma on at least 95 % of the sunlit samples of every seed
    (measured 100 % for both). With the second-order transition matrix the EKF on MRPs fell to
    77 % (seed 2, without the albedo) and 63 % (with it): that approximation gave it information
    about the sun line that no measurement had; the exact matrix does not."""
    for method in ("ekf", "mekf"):
        for with_albedo in (False, True):
            inside = css_only_runs[method, with_albedo][:, 2]
            assert np.all(inside >= 0.95), (method, with_albedo, inside)


@pytest.mark.parametrize("scenario", ["model4", "ar"])
def test_the_two_settings_a_user_types_give_the_multiplicative_ekf(scenario):
    """`--set filter.sensors=css --set filter.albedo_in_model=true` and nothing else: the
    scenario's method = "auto" runs the MEKF (the same estimates as method=mekf, bit for bit, not
    the EKF's)."""
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    typed = _css_only_log(1, None, True, scenario).instance("filter")["sigma_BN_est"]
    mekf = _css_only_log(1, "mekf", True, scenario).instance("filter")["sigma_BN_est"]
    ekf = _css_only_log(1, "ekf", True, scenario).instance("filter")["sigma_BN_est"]
    assert np.array_equal(typed, mekf)
    assert not np.array_equal(typed, ekf)


def test_css_only_with_the_albedo_in_the_ar_scenario():
    """paper-attitude-ar, seeds 1-3, first 1000 s, as a user types it (method auto): mean 1.96 deg
    (target 2.0) against 2.35 for the same MEKF with the AR estimate removed instead and 3.49 for
    the scenario's EKF with it removed. Seed by seed the comparison says little: without the
    albedo the error about the sun line stays near the seeded start error (seed 1 starts small)."""
    from cosim.analysis import evaluate
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)

    def mean(method, with_albedo):
        return np.mean([evaluate.attitude_errors(_css_only_log(seed, method, with_albedo, "ar"),
                                                 until=1000.0)["mean_deg"] for seed in (1, 2, 3)])
    typed, removed = mean(None, True), mean("mekf", False)
    assert typed <= 2.0 and typed < 0.9 * removed, (typed, removed)


def test_mekf_with_the_albedo_nees_within_its_95_percent_bounds_over_12_seeds():
    """CSS-only MEKF with the albedo in its model through the co-simulation: the NEES averaged over
    12 seeds inside chi-square(36)/12's 95 % bounds (measured 3.04, 99 % of the steps), the error
    about the sun line inside 3 sigma on >= 95 % of every seed's sunlit samples."""
    from scipy.stats import chi2
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    runs = [_css_only(seed, "mekf", True) for seed in range(1, 13)]
    late = np.array([r[3] for r in runs])[:, 100:].mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 36) / 12
    assert lo < late.mean() < hi, (late.mean(), lo, hi)
    inside = [r[2] for r in runs]
    assert min(inside) >= 0.95, inside


@pytest.mark.parametrize("method", ["ekf", "mekf"])
def test_sun_alone_leaves_the_rotation_about_the_sun_line_unseen(method):
    """CSS alone, no albedo, a tumbling spacecraft, exact gyro and noise-free currents: nothing
    measures the rotation about the (inertial) sun line, so its variance must not fall below its
    start plus the gyro's noise. Both filters keep it (measured after 600 s: EKF on MRPs 1.08 x
    its start, MEKF 1.20 x). With the second-order transition matrix the EKF on MRPs fell to
    0.47 x: that approximation, not the MRPs, gave it information no measurement had."""
    from fmus.common.attitude import mrp_compose_tuple, mrp_of_rotation_vector
    from fmus.estimators.css_model import direct_currents
    s_N = (0.6, 0.0, 0.8)
    omega = (0.03, -0.05, 0.02)
    sigma = (0.1, -0.2, 0.3)
    flt = af.AttitudeFilterCore(C, method=method, sensors="css", seed=3, init_error_deg=3.0)
    flt.start(sigma, omega)

    def along_var():
        s_B = mrp_to_dcm(flt.sigma) @ np.array(s_N)
        P = flt.mrp_covariance()
        g = np.array(af._rotation_gain(*flt.sigma)).T @ s_B
        return float(g @ P @ g)

    start = along_var()
    for _ in range(600):
        sigma = mrp_compose_tuple(sigma, mrp_of_rotation_vector(*omega))
        s_B = mrp_to_dcm(sigma) @ np.array(s_N)
        flt.step(1.0, omega, (0.0,) * 3, (0.0,) * 3, s_N, (0.0,) * 3, 1.0, AU,
                 currents=direct_currents(C, s_B.tolist(), 1.0), albedo_currents=[0.0] * len(C))
    ratio = along_var() / start
    assert ratio > 0.95, ratio             # the gyro noise only adds


def test_an_iterated_update_counts_each_sample_once():
    """albedo_iterations = 4 against 1 on the same noise-free readings from a 4 deg error: the
    same counters (the samples used, refused and skipped counted once, not per iteration), and
    both within a degree of the truth after three steps (measured 0.23 and 0.30 deg: iterating
    does not by itself land nearer)."""
    from fmus.estimators.css_model import direct_currents
    model = OnboardAlbedo(C, onboard_map("lookup", 3.0))
    rng = np.random.default_rng(11)
    r, sigma, s_N, gmst = _position(rng, 30.0), tuple(_attitude(rng)), (1.0, 0.0, 0.0), 0.3
    s_B = (mrp_to_dcm(sigma) @ np.array(s_N)).tolist()
    I_alb, _ = model.currents(np.array(sigma), r, SUN, gmst, jacobian=False)
    currents = (np.array(direct_currents(C, s_B, 1.0)) + I_alb).tolist()
    errors = {}
    for n in (1, 4):
        flt = af.AttitudeFilterCore(C, method="mekf", sensors="css", onboard=model, seed=2,
                                    init_error_deg=4.0, albedo_iterations=n, gate=0.0)
        flt.start(sigma, (0.0,) * 3)
        for _ in range(3):
            flt.step(1.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, s_N, (0.0,) * 3, 1.0, AU,
                     currents=currents, r_BN_N=r.tolist(), gmst=gmst)
        errors[n] = (math.degrees(af.attitude_error(flt.sigma, sigma)[0]), flt.css_used,
                     flt.css_rejected, flt.css_skipped)
    assert errors[1][1:] == errors[4][1:], errors
    assert errors[1][0] < 1.0 and errors[4][0] < 1.0, errors
