"""The AR albedo estimators: the one kernel (stage 1 RLS, stage 2 companion-form Kalman filter)
against synthetic AR processes, its two front-ends, and the offline order selection."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.ar_order import aic_order, ar_fit
from fmus.common.errors import ConfigError
from fmus.css_albedo.constellation import Constellation
from fmus.estimators.ar import AlbedoEstimatorCore, PhotodiodeAlbedoCore
from fmus.estimators.ar_kernel import ArKernel, damped_trend, sees_sunlit_ground

from needs_data import require_albedo_data

C = Constellation.default()


def _ar2_series(phi, n, noise, components=3, seed=0):
    r = np.random.default_rng(seed)
    z = np.zeros((components, n))
    for k in range(2, n):
        z[:, k] = phi[0] * z[:, k - 1] + phi[1] * z[:, k - 2] + noise * r.standard_normal(components)
    return z


def test_stage_one_recovers_the_parameters_of_a_synthetic_ar_process():
    phi = (1.6, -0.8)
    z = _ar2_series(phi, 4000, 0.1)
    kernel = ArKernel(2, 3, [1.0, 0.0], 1e3)
    for k in range(z.shape[1]):
        kernel.learn(z[:, k])
    assert np.abs(kernel.phi.T - phi).max() < 0.02, kernel.phi
    fitted, var = ar_fit(z[0], 2)
    assert np.allclose(fitted, kernel.phi[:, 0], atol=0.01) and abs(var / 0.01 - 1) < 0.1


def test_stage_one_learns_only_where_told():
    z = _ar2_series((1.6, -0.8), 2000, 0.1, components=2)
    kernel = ArKernel(2, 2, [1.0, 0.0], 1e3, forgetting=0.999)
    for k in range(z.shape[1]):
        kernel.learn(z[:, k], use=np.array([True, False]))
    assert np.abs(kernel.phi[:, 0] - (1.6, -0.8)).max() < 0.05
    assert kernel.phi[:, 1].tolist() == [1.0, 0.0]              # never corrected
    assert np.allclose(kernel.gamma[:, :, 1], np.eye(2) * 1e3)  # nor forgotten


def test_aic_picks_the_order_of_a_synthetic_process():
    # Akaike's criterion overfits now and then, never underfits with this much data
    orders = [aic_order(_ar2_series((1.6, -0.8), 3000, 0.1, 1, seed=s)[0], p_max=6)
              for s in range(10)]
    assert min(orders) == 2 and orders.count(2) >= 7, orders
    picks = []
    for seed in range(10):
        white = np.random.default_rng(100 + seed).standard_normal(3000)
        ar1 = np.zeros(3000)
        for k in range(1, 3000):
            ar1[k] = 0.7 * ar1[k - 1] + white[k]
        picks.append(aic_order(ar1, p_max=6))
    assert picks.count(1) >= 6, picks


def test_stage_two_reduces_the_noise_of_a_known_ar_process():
    clean = _ar2_series((1.6, -0.8), 2000, 0.05)
    noisy = clean + 0.3 * np.random.default_rng(9).standard_normal(clean.shape)
    kernel = ArKernel(2, 3, [1.6, -0.8], 0.0)
    kernel.restart(noisy[:, 0], np.eye(2)[:, :, None] * np.full((1, 1, 3), 0.09))
    est = []
    for k in range(1, clean.shape[1]):
        kernel.predict(0.05 ** 2)
        kernel.correct(noisy[:, k] - kernel.x[0], 1.0, np.full(3, 0.09))
        est.append(kernel.x[0].copy())
    err = np.array(est).T - clean[:, 1:]
    assert np.sqrt(np.mean(err ** 2)) < 0.5 * 0.3


def test_the_damped_trend_prior_is_the_same_process_at_any_step():
    """phi = [1 + rho, -rho], rho = exp(-dt / tau): two steps of 0.5 s give the step change's
    correlation of one step of 1 s; the random walk for tau = 0."""
    one, half = damped_trend(2, 16.2, 1.0), damped_trend(2, 16.2, 0.5)
    assert -one[1] == pytest.approx((-half[1]) ** 2)
    assert damped_trend(3, 0.0, 1.0).tolist() == [1.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match="ar_order=1 cannot hold the damped-trend prior"):
        PhotodiodeAlbedoCore(C, ar_order=1)
    PhotodiodeAlbedoCore(C, ar_order=1, trend_tau=0.0)
    PhotodiodeAlbedoCore(C, ar_order=3)          # the trend prior for any p >= 2


def test_no_albedo_measurement_without_sunlit_ground_in_view():
    r = np.array([7.1e6, 0.0, 0.0])
    assert sees_sunlit_ground(r, [1.0, 0.0, 0.0])
    assert sees_sunlit_ground(r, [0.0, 1.0, 0.0])              # terminator below
    assert not sees_sunlit_ground(r, [-1.0, 0.0, 0.0])         # deep night
    core = AlbedoEstimatorCore(C)
    out = core.step([0.5, 0.1, 0.0], [0, 0, 0], [-1.0, 0, 0], 0.0, 1.496e11, r)
    assert out["albedo_visible"] == [0.0] and out["albedo_est_B"] == [0.0, 0.0, 0.0]


def test_nan_inputs_skip_the_update_and_are_counted():
    core = AlbedoEstimatorCore(C)
    r = [7.1e6, 0, 0]
    core.step([0.5, 0.1, 0.0], [0, 0, 0], [1.0, 0, 0], 1.0, 1.496e11, r)
    before = core.kernel.x.copy()
    out = core.step([np.nan, 0.1, 0.0], [0, 0, 0], [1.0, 0, 0], 1.0, 1.496e11, r)
    assert out["skipped"] == [1.0] and np.array_equal(core.kernel.x, before)


def test_bad_estimator_settings_are_refused_with_the_allowed_values():
    with pytest.raises(ConfigError, match="mode='x': choose one of ar, model"):
        AlbedoEstimatorCore(C, mode="x")
    with pytest.raises(ConfigError, match="attitude_lag_steps=-1 must be an integer >= 0"):
        PhotodiodeAlbedoCore(C, attitude_lag_steps=-1)


def test_the_process_noise_is_per_second():
    """q [A^2/s] is a variance per second: the model-driven filter of a constant albedo vector
    seen with its stated noise reaches the steady state of a random walk, P = sqrt(q dt r) per
    sample; at half the step its RMS error is 2^-1/4 = 0.84 of the 1-s one (with q per step it
    would be the same)."""
    from fmus.estimators.css_model import predicted_vector
    r, s_N = [7.1e6, 0.0, 0.0], [1.0, 0.0, 0.0]
    truth = np.array([0.2, 0.1, 0.0])
    y0 = np.array(predicted_vector(C, s_N, 1.0)) + truth
    errors = {}
    for dt in (1.0, 0.5):
        gen = np.random.default_rng(3)
        core = AlbedoEstimatorCore(C, mode="model", q=1e-6, frame="body")
        std = np.sqrt(core.r)
        err = []
        for k in range(int(20000 / dt)):
            y = y0 + std * gen.standard_normal(3)
            out = core.step(y.tolist(), [0.0] * 3, s_N, 1.0, 1.496e11, r,
                            albedo_model_B=[0.0] * 3, dt=dt)
            if k * dt > 2000:
                err.append(np.array(out["albedo_est_B"]) - truth)
        errors[dt] = float(np.sqrt(np.mean(np.square(err))))
    assert 0.78 < errors[0.5] / errors[1.0] < 0.9, errors


def test_the_ar_prior_identification_example_runs_and_names_its_choice():
    """examples/identify_ar_prior.py: the maximum-likelihood (trend_tau, rate_std) from the
    measured currents of paper-albedo on seeds the tables do not score (no truth albedo
    involved)."""
    data = require_albedo_data()
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, str(root / "examples" / "identify_ar_prior.py"),
                           "--stop-time", "400"],
                          env=dict(os.environ, ALBEDO_COSIM_DATA=str(data)),
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert "maximum likelihood: trend_tau" in done.stdout, done.stdout


def _plain_ar_step(x, P, phi, G, h, q, e_of, H, R, use):
    """One predict, correct, learn of the two stages in plain numpy on (p, c) and (p, p, c)
    arrays, written from the formulas of fmus.estimators.ar_kernel's docstring (no fused blocks);
    ``e_of(x0)`` gives the innovation of the predicted first state."""
    p = len(x)
    F_x = np.einsum("ic,ic->c", phi, x)
    FP0 = np.einsum("ic,ijc->jc", phi, P)            # first row of F P
    Pn = np.empty_like(P)
    Pn[0, 0] = np.einsum("jc,jc->c", FP0, phi) + q
    Pn[0, 1:] = FP0[:-1]
    Pn[1:, 0] = np.einsum("ijc,jc->ic", P[:-1], phi)
    Pn[1:, 1:] = P[:-1, :-1]
    x = np.concatenate([F_x[None], x[:-1]])
    e = e_of(x[0])
    PH = Pn[:, 0] * H
    K = PH * (use / (H * PH[0] + R))
    x = np.maximum(x + K * e, 0.0)
    Pn = Pn - K[:, None] * PH[None]
    gx = np.einsum("ijc,jc->ic", G, h)
    Kr = gx * (use / (1.0 + np.einsum("ic,ic->c", h, gx)))
    phi = phi + Kr * (x[0] - np.einsum("ic,ic->c", h, phi))
    G = G - Kr[:, None] * gx[None]
    return x, Pn, phi, G, np.concatenate([x[:1], h[:-1]])


@pytest.mark.parametrize("p", [1, 2, 3])
def test_the_fused_kernel_computes_the_plain_formulas(p):
    """The kernel's fused [x | P] and [phi; Gamma] blocks against the plain formulas over 200
    steps of a noisy AR(2) series on 5 channels (some not corrected): the same numbers to
    rounding (1e-12 of the values' size)."""
    rng = np.random.default_rng(p)
    c = 5
    z = _ar2_series((1.6, -0.8), 260, 0.05, components=c, seed=p) + 1.0
    phi0 = damped_trend(p, 17.5 if p > 1 else 0.0, 1.0)
    kernel = ArKernel(p, c, phi0, 0.1)
    P0 = np.repeat((np.eye(p) * 0.01)[:, :, None], c, axis=2)
    kernel.restart(z[:, 0], P0)
    x, P = kernel.x.copy(), P0.copy()
    phi, G, h = kernel.phi.copy(), kernel.gamma.copy(), np.zeros((p, c))
    for k in range(p):                                   # the history first
        kernel.learn(z[:, k])
        h = np.concatenate([z[None, :, k], h[:-1]])
    R, H = np.full(c, 0.05 ** 2), 0.5 + rng.random(c)
    for k in range(p, 200):
        use = rng.random(c) < 0.8
        x, P, phi, G, h = _plain_ar_step(x, P, phi, G, h, 1e-4, lambda x0: z[:, k] - H * x0,
                                         H, R, use)
        kernel.predict(1e-4)
        kernel.correct(z[:, k] - H * kernel.x[0], H, R, use)
        kernel.clamp()
        kernel.learn(kernel.x[0], use)
        for name, want, got in (("x", x, kernel.x), ("P", P, kernel.P), ("phi", phi, kernel.phi),
                                ("gamma", G, kernel.gamma), ("history", h, kernel.history)):
            err = np.abs(got - want).max()
            assert err <= 1e-12 * max(1.0, np.abs(want).max()), (k, name, err)


def test_a_restored_photodiode_core_continues_as_the_original():
    """The kernel's x, P, phi, Gamma are views of its state blocks: a snapshot (pickled, as an
    FMU state is) restores them as views, and the restored core computes what the original does."""
    from fmus.common import state
    from fmus.estimators.css_model import direct_currents

    s_N = [0.6, 0.7, 0.38]
    s_N = (np.array(s_N) / np.linalg.norm(s_N)).tolist()
    r = [7.1e6 * v for v in s_N]
    rng = np.random.default_rng(5)

    def run(core, n, seed):
        r_ = np.random.default_rng(seed)
        outs = []
        for k in range(n):
            sigma = [0.1 + 0.01 * k, 0.2, 0.3]
            I = np.maximum(np.array(direct_currents(C, s_N, 1.0)) + 0.03
                           + 0.02 * r_.standard_normal(len(C)), 0.0)
            outs.append(core.step(I.tolist(), sigma, s_N, 1.0, 1.496e11, r,
                                  [0.01, 0.0, 0.0], [1e-6] * 3))
            outs[-1] = {name: list(v) for name, v in outs[-1].items()}
        return outs

    core = PhotodiodeAlbedoCore(C, attitude_lag=1.0)
    run(core, 10, int(rng.integers(100)))
    blob = state.dumps(core.snapshot())
    first = run(core, 10, 7)
    core.restore(state.loads(blob))
    kernel = core.kernel
    assert kernel.x.base is kernel.stage2 and kernel.phi.base is kernel.stage1
    assert run(core, 10, 7) == first
