"""The filters' LAPACK calls and normal CDF without scipy (issue 24's start-up): the Cholesky solve,
whitening and check in numpy's bundled OpenBLAS equal scipy's wrappers (the whitening also the
dense formulas), the erfc-based CDF is within its
documented tolerance of scipy's ndtr, and a run of paper-attitude-ar does not import scipy."""

import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg.lapack import dposv, dpotrf, dtrtrs
from scipy.special import ndtr

from fmus.estimators import lapack
from fmus.estimators.kalman import kalman_update, repair_covariance
from fmus.estimators.readings import clipped_gaussian, normal_cdf
from needs_data import require_albedo_data


def _systems(count, seed=1):
    """Random (S, HP, e) of the filters' sizes: m rows up to 30, n = 6, 10, 54 or 102 states; S
    symmetric positive definite but, as H P H^T + R in floating point, not exactly symmetric."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        m, n = int(rng.integers(1, 31)), int(rng.choice([6, 10, 54, 102]))
        A = rng.normal(size=(m, m))
        S = A @ A.T + m * rng.uniform(0.01, 2.0) * np.eye(m) + 1e-9 * rng.normal(size=(m, m))
        yield S, rng.normal(size=(m, n)), rng.normal(size=m)


def _scipy_solve(S, HP, e):
    rhs = np.empty((HP.shape[0], HP.shape[1] + 1))
    rhs[:, :-1], rhs[:, -1] = HP, e
    _, solved, info = dposv(S.copy(), rhs, overwrite_a=1, overwrite_b=1)
    return solved, info


def _scipy_whiten(S, HP, e):
    rhs = np.empty((HP.shape[0], HP.shape[1] + 1))
    rhs[:, :-1], rhs[:, -1] = HP, e
    U, info = dpotrf(S.copy(), lower=0, clean=1)
    whitened, info2 = dtrtrs(U, rhs, lower=0, trans=1)
    return whitened, max(info, info2)


@pytest.fixture(params=["numpy", "scipy"])
def backend(request, monkeypatch):
    """Both paths of fmus.estimators.lapack: numpy's OpenBLAS (where found) and the fallback."""
    if request.param == "scipy":
        monkeypatch.setattr(lapack, "_posv", None)
        monkeypatch.setattr(lapack, "_potrf", None)
        monkeypatch.setattr(lapack, "_trtrs", None)
    elif lapack._posv is None:
        pytest.skip(f"numpy's bundled LAPACK not found (backend {lapack.BACKEND})")
    return request.param


def test_numpy_wheels_lapack_is_found():
    # the wheels this project installs (numpy >= 2 on Linux) bundle OpenBLAS with LAPACKE
    assert lapack.BACKEND == "numpy's OpenBLAS", lapack.BACKEND


@pytest.mark.parametrize("which", ["solve", "whiten"])
def test_cholesky_solve_and_whiten_equal_scipy(backend, which):
    ours, reference = {"solve": (lapack.cholesky_solve, _scipy_solve),
                       "whiten": (lambda *a: _transposed(lapack.cholesky_whiten(*a)),
                                  _scipy_whiten)}[which]
    worst, unequal = 0.0, 0
    for S, HP, e in _systems(400):
        want, want_info = reference(S, HP, e)
        got, info = ours(S.copy(), HP, e)
        assert info == want_info == 0, (info, want_info)
        worst = max(worst, float(np.max(np.abs(got - want) / np.maximum(np.abs(want), 1e-300))))
        unequal += int(not np.array_equal(got, want))
    assert worst <= 1e-12, (backend, which, f"largest relative difference {worst:.3g}, "
                            f"tolerance 1e-12", unequal)


def _transposed(found):
    """cholesky_whiten's (whitened (n + 1, m), info) as scipy's ((m, n + 1), info)."""
    return found[0].T, found[1]


def test_cholesky_solve_refuses_what_is_not_positive_definite(backend):
    S = np.diag([1.0, -1e-3, 2.0])
    _, info = lapack.cholesky_solve(S, np.ones((3, 6)), np.ones(3))
    assert info == 2, info
    dx, P, ok, d2 = kalman_update(None, np.eye(6), np.ones(3), np.eye(3, 6), np.diag([1.0, -2.0, 1.0]))
    assert not ok and d2 == np.inf and np.array_equal(P, np.eye(6)) and not dx.any(), (ok, d2)


def test_cholesky_whiten_gives_the_dense_update(backend):
    # Y = U^-T H P, y = U^-T e: (H P)^T S^-1 H P = Y^T Y, e^T S^-1 e = y . y, (H P)^T S^-1 e = Y^T y
    worst = 0.0
    for S, HP, e in _systems(200, seed=2):
        Su = np.triu(S) + np.triu(S, 1).T                    # the triangle it reads
        whitened, info = lapack.cholesky_whiten(S, HP, e)
        assert info == 0, info
        n = HP.shape[1]
        Yt, y = whitened[:n], whitened[n]
        for got, want in ((Yt @ Yt.T, HP.T @ np.linalg.solve(Su, HP)),
                          (np.array([y @ y]), np.array([e @ np.linalg.solve(Su, e)])),
                          (Yt @ y, HP.T @ np.linalg.solve(Su, e))):
            scale = max(1e-300, float(np.abs(want).max()))
            worst = max(worst, float(np.abs(got - want).max()) / scale)
    assert worst <= 1e-12, (backend, f"largest difference {worst:.3g} of the largest entry, "
                                     "tolerance 1e-12 (S's condition number below about 400)")


def test_cholesky_whiten_refuses_what_is_not_positive_definite(backend):
    S = np.diag([1.0, -1e-3, 2.0])
    _, info = lapack.cholesky_whiten(S, np.ones((3, 102)), np.ones(3))
    assert info == 2, info
    P0 = np.eye(102)                                  # a large covariance: the whitened update
    dx, P, ok, d2 = kalman_update(None, P0, np.ones(3), np.eye(3, 102), np.diag([1.0, -2.0, 1.0]))
    assert not ok and d2 == np.inf and P is P0 and not dx.any(), (ok, d2)


def test_positive_definite_check_equals_scipy(backend):
    rng = np.random.default_rng(3)
    decided = set()
    for _ in range(400):
        n = int(rng.choice([6, 10, 54, 102]))
        B = rng.normal(size=(n, n))
        P = B @ B.T - rng.uniform(0.0, 3.0) * 0.1 * n * np.eye(n)
        want = dpotrf(P, lower=1, clean=0)[1] == 0
        assert lapack.is_positive_definite(P) == want, (backend, n)
        decided.add(want)
    assert decided == {True, False}, decided          # both answers were exercised
    fixed, repaired = repair_covariance(np.diag([1e-4, 1e-4, -1e-6, 1e-6, 1e-6, 1e-6]))
    assert repaired and lapack.is_positive_definite(fixed), np.linalg.eigvalsh(fixed)


def test_normal_cdf_within_its_tolerance_of_ndtr():
    rng = np.random.default_rng(0)
    a = np.concatenate([3.0 * rng.normal(size=100_000), rng.uniform(-30.0, 40.0, 100_000),
                        np.linspace(-10.0, 10.0, 20_001), [0.0, -0.0, np.inf, -np.inf]])
    got, want = normal_cdf(a), ndtr(a)
    absolute = np.abs(got - want)
    assert absolute.max() <= 2.3e-16, absolute.max()
    relative = absolute[want > 0] / want[want > 0]
    assert relative.max() <= 3e-14, relative.max()
    assert np.isnan(normal_cdf(np.array([np.nan])))[0]
    assert normal_cdf(np.zeros((2, 3))).shape == (2, 3)


def test_clipped_gaussian_scalar_and_array_agree():
    mu = np.array([-0.05, -0.01, 0.0, 0.02, 0.3])
    mean, var, slope = clipped_gaussian(mu, 0.02)
    for i, m in enumerate(mu):
        assert clipped_gaussian(float(m), 0.02) == (mean[i], var[i], slope[i]), m


def test_a_run_does_not_import_scipy(tmp_path):
    data = require_albedo_data()
    code = ("import sys\nfrom cosim.cli import run_cli\n"
            f"status = run_cli(['run', 'paper-attitude-ar', '--stop-time', '3', '--out', "
            f"{str(tmp_path / 'run.mcap')!r}])\n"
            "print(status, sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))\n")
    env = dict(os.environ, ALBEDO_COSIM_DATA=str(data))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=600)
    assert done.stdout.strip().splitlines()[-1:] == ["0 []"], (done.stdout, done.stderr[-2000:])
