"""The paper's albedo and attitude scenarios through the co-simulation, errors from the MCAP logs
(first 1000 s, means over three seeds): Table 4 and Table 5."""

import os

import numpy as np

import pytest

from conftest import ALBEDO_DATA
from cosim.analysis.tables import table4, table5
from needs_data import require_albedo_data

SEEDS = (1, 2, 3)


@pytest.fixture(autouse=True)
def data(monkeypatch, tmp_path_factory):
    require_albedo_data()                  # skipped on a machine without it; failed in CI
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


@pytest.fixture(scope="module")
def albedo_table(tmp_path_factory):
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    return table4(SEEDS)


@pytest.fixture(scope="module")
def albedo_table_unclipped(tmp_path_factory):
    """Table 4 with the paper's CSS model, Eq. 7: noise on the current, no clipping at 0."""
    import cosim.analysis.tables as paper

    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    run = paper._run
    try:
        paper._run = lambda name, seed, overrides=(), **kw: run(
            name, seed, list(overrides) + ["css.clip_at_zero=false", "ar_pd.clipped=false"], **kw)
        return table4(SEEDS)
    finally:
        paper._run = run


def test_table4_paper_ar_beats_model4_by_the_papers_ratio_under_eq7(albedo_table_unclipped):
    ar = albedo_table_unclipped["AR Model"]["estimation"][0]
    model4_only = albedo_table_unclipped["Model 4"]["model_only"][0]
    raw = albedo_table_unclipped["raw measurement"]["estimation"][0]
    # the paper's ratio 0.0094 / 0.0277 = 0.34, and at most 0.6 of the raw measurement's own error
    assert ar <= 0.34 * model4_only, (ar, model4_only)
    assert ar <= 0.6 * raw, (ar, raw)


def test_table4_clipped_photodiodes_the_ar_per_photodiode_beats_the_vector_ar(albedo_table):
    """A clipped dark photodiode reads max(0, a + e), whose mean exceeds a; summed into the vector
    (Eq. 25) that bias looks like albedo to the paper's AR. The AR per photodiode models the clip."""
    per = albedo_table["AR Model (photodiodes)"]["estimation"][0]
    vector = albedo_table["AR Model"]["estimation"][0]
    raw = albedo_table["raw measurement"]["estimation"][0]
    assert per < 0.85 * vector and per <= 0.5 * raw, (per, vector, raw)


@pytest.mark.xfail(strict=True, reason="not met with clipped photodiodes: AR per photodiode 0.42 "
                   "x Model 4 alone, the vector AR 0.52 (seeds 1-3); 0.22 without clipping")
def test_table4_clipped_photodiodes_ar_against_model4_target(albedo_table):
    per = albedo_table["AR Model (photodiodes)"]["estimation"][0]
    model4_only = albedo_table["Model 4"]["model_only"][0]
    assert per <= 0.34 * model4_only, (per, model4_only)


def test_table4_every_model_driven_filter_improves_on_its_model_where_the_model_is_poor(
        albedo_table_unclipped):
    for i in (1, 4):                       # all-sky and 0.29 are far from the clear-sky reference
        row = albedo_table_unclipped[f"Model {i}"]
        assert row["estimation"][0] < 0.5 * row["model_only"][0], (i, row)


# Table 5 on both CSS paths with the baselines, seeds 1-3: each row within +-25 % of the value
# docs/photodiodes.md documents (a 2x regression, or a truth leak, falls outside); the photodiode
# rows of benchmarks/estimator_targets.py table5 measured again on b2f9989 (after issue 22's merges),
# the vector rows after issue 22's merge (the svd_ekf rows from before)
DOCUMENTED = {
    ("tam", "none", "ekf", "photodiodes"): 0.458,
    ("tam_css", "model4", "ekf", "photodiodes"): 0.185,
    ("tam_css", "ar", "ekf", "photodiodes"): 0.202,
    ("tam_css", "none", "ekf", "photodiodes"): 0.203,
    ("tam_css", "exact", "ekf", "photodiodes"): 0.185,
    ("tam_css", "model4", "svd_ekf", "photodiodes"): 0.211,
    ("tam_css", "ar", "svd_ekf", "photodiodes"): 0.202,
    ("tam_css", "model4", "svd", "photodiodes"): 2.126,
    ("tam_css", "ar", "svd", "photodiodes"): 2.056,
    ("tam_css", "exact", "svd", "photodiodes"): 2.070,
    ("css", "model4", "ekf", "photodiodes"): 2.267,
    ("css", "ar", "ekf", "photodiodes"): 3.034,
    ("tam_css", "model4", "ekf", "vector"): 0.448,
    # measured with css_model_tau = 16.6 s (the integrated autocorrelation, issue 22); 0.299 was
    # this row with the lag-1 time of 3.0 s before it (docs/photodiodes.md, "Table 5")
    ("tam_css", "ar", "ekf", "vector"): 0.386,
    ("tam_css", "model4", "svd", "vector"): 11.237,
}
BANDS = {case: (0.75 * value, 1.25 * value) for case, value in DOCUMENTED.items()}


@pytest.fixture(scope="module")
def attitude_table(tmp_path_factory):
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    return table5(SEEDS, cases=list(BANDS))


@pytest.mark.parametrize("case", list(BANDS), ids=lambda c: "-".join(c))
def test_table5_row_within_its_band(attitude_table, case):
    lo, hi = BANDS[case]
    got = attitude_table[case]
    assert lo <= got["mean_deg"] <= hi, (case, got["mean_deg"], got["per_seed"], (lo, hi))


def test_every_css_ekf_row_beats_gyro_and_magnetometer_alone(attitude_table):
    baseline = attitude_table[("tam", "none", "ekf", "photodiodes")]["mean_deg"]
    for case, row in attitude_table.items():
        if case[0] == "tam_css" and case[2] == "ekf" and case[3] == "photodiodes":
            assert row["mean_deg"] <= 0.6 * baseline, (case, row["mean_deg"], baseline)


@pytest.mark.parametrize("case", [("tam_css", "model4", "svd", "photodiodes"),
                                  ("tam_css", "ar", "svd", "photodiodes")],
                         ids=lambda c: "-".join(c))
def test_the_svd_publishes_a_covariance_that_bounds_its_error(attitude_table, case):
    """The single-frame SVD's published covariance (Wahba's problem's): the error inside its
    3 sigma on >= 90 % of the steps after 100 s, and that 3 sigma not more than 8 x the mean
    error, on every seed (before: the gyro-propagated prior, 3 sigma ~10 deg at 200 s against a
    1.4 deg error)."""
    row = attitude_table[case]
    assert min(row["inside_3sigma"]) >= 0.9, row
    assert max(row["sigma_ratio"]) <= 8.0, row


@pytest.mark.parametrize("case", [("tam_css", "model4", "ekf", "vector"),
                                  ("tam_css", "ar", "ekf", "vector")], ids=lambda c: "-".join(c))
def test_the_vector_path_ekf_bounds_its_error_with_its_3_sigma(attitude_table, case):
    """The summed vector weighed by what the correction leaves in it (css_model_std with the
    white-noise equivalent of css_model_tau): the error inside 3 sigma on >= 90 % of the steps
    after 100 s on every seed (measured 99.7-100 %)."""
    assert min(attitude_table[case]["inside_3sigma"]) >= 0.9, attitude_table[case]


def test_the_css_only_ekf_bounds_its_error_with_its_3_sigma(attitude_table):
    row = attitude_table[("css", "model4", "ekf", "photodiodes")]
    assert min(row["inside_3sigma"]) >= 0.9, row


def test_css_only_is_worse_and_mostly_about_the_sun_line(attitude_table):
    css = attitude_table[("css", "ar", "ekf", "photodiodes")]
    both = attitude_table[("tam_css", "ar", "ekf", "photodiodes")]
    assert css["mean_deg"] > both["mean_deg"]
    assert css["sun_line_mean_deg"] > both["sun_line_mean_deg"]


def test_svd_bound_under_design_noise_is_above_the_papers_svd_and_falls_with_cleaner_noise():
    """examples/svd_bounds.py: the SVD with the albedo removed exactly is limited by the CSS noise
    model; under DESIGN.md's (2 % of I_max on every photodiode) even that bound exceeds the
    paper's SVD error with Model 4 (1.87 deg), and it falls with less noise."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    env = dict(os.environ, ALBEDO_COSIM_DATA=str(ALBEDO_DATA))
    root = Path(__file__).resolve().parent.parent
    done = subprocess.run([sys.executable, str(root / "examples" / "svd_bounds.py")], cwd=root,
                          env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    means = {m.group(1).strip(): float(m.group(2)) for m in
             re.finditer(r"^(.+?)\s{2,}([0-9.]+)\s+[0-9.]+\s+[0-9.]+$", done.stdout, re.M)}
    assert len(means) == 6, done.stdout
    assert means["logged, albedo removed exactly"] > 1.87, done.stdout
    assert (means["absolute noise, all photodiodes"] > means["relative noise"]
            > means["no CSS noise"]), done.stdout
    assert means["logged, Model 4 correction"] > means["logged, albedo removed exactly"], done.stdout


def _nees_series(log):
    """Per step NEES of the filter's MRP against the truth, with its logged covariance."""
    from cosim.analysis.evaluate import consistency
    return consistency(log)["nees"]


@pytest.mark.parametrize("correction", ["model4", "ar"])
def test_ekf_nees_within_its_95_percent_bounds_over_12_seeds(correction, tmp_path_factory):
    """The TAM+CSS EKF on the photodiode path, through the co-simulation with the albedo and its
    correction: NEES averaged over 12 seeds inside chi-square(36)/12's 95 % bounds."""
    from scipy.stats import chi2

    from cosim.analysis.tables import _run, attitude_scenario

    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    runs = 12
    series = np.array([_nees_series(_run("nees", seed, [], scenario=attitude_scenario(
        correction, seed=seed))) for seed in range(1, runs + 1)])
    late = series[:, 100:].mean(axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * runs) / runs
    inside = float(np.mean((late > lo) & (late < hi)))
    assert lo < late.mean() < hi, (late.mean(), lo, hi)
    assert inside > 0.8, inside


def _mean_error(correction, seed, stop_time=1000.0, step=None, faults=None, extra=()):
    from cosim.analysis import evaluate
    from cosim.analysis.tables import _run, attitude_scenario, table5_case_overrides
    sc = attitude_scenario(correction, seed=seed, stop_time=stop_time, step_size=step)
    if faults:
        sc.faults = faults                  # [[faults]] tables, as a scenario file gives them
    case = ("tam_css", correction, "ekf", "photodiodes")
    log = _run(sc.name, seed, table5_case_overrides(case) + list(extra), scenario=sc)
    return evaluate.attitude_errors(log, until=stop_time)["series_deg"]


def test_a_two_second_gyro_dropout_costs_little():
    """paper-attitude-model4, seed 1, the gyro lost over 30-32 s (a fault table): the mean error
    over 33-120 s within 1.3 x the run without it (measured 1.054 on seed 1, 1.062 / 0.904 on
    seeds 2 / 3: benchmarks/estimator_targets.py dropout)."""
    plain = _mean_error("model4", 1, stop_time=120.0)
    cut = _mean_error("model4", 1, stop_time=120.0, faults=[
        {"signal": "truth.omega_meas_B", "start": 30.0, "stop": 32.0, "kind": "nan"}])
    assert cut[33:121].mean() <= 1.3 * plain[33:121].mean(), (cut[33:121].mean(),
                                                               plain[33:121].mean())


def test_half_the_step_with_the_same_noise_density_gives_the_same_error():
    """paper-attitude-model4, seed 1, at 0.5-s steps with the sensors' noise per sample raised
    by sqrt 2 (the same noise density: the same information per second) against 1-s steps: the
    mean error over the first 1000 s within +-25 % (every estimator constant is per second)."""
    r2 = 2 ** 0.5
    density = [f"shared.css_noise_std={0.02 * r2}", f"truth.tam_noise_std={300e-9 * r2}",
               f"filter.tam_noise_std={300e-9 * r2}", f"truth.gyro_noise_std={1e-4 * r2}",
               f"filter.gyro_noise_std={1e-4 * r2}"]
    one = _mean_error("model4", 1).mean()
    half = _mean_error("model4", 1, step=0.5, extra=density).mean()
    assert 0.75 * one <= half <= 1.25 * one, (half, one)
