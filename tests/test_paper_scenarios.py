"""The paper's albedo and attitude scenarios through the co-simulation, errors from the MCAP logs
(first 1000 s, means over three seeds): Table 4 and Table 5."""

import os

import pytest

from conftest import ALBEDO_DATA
from cosim.paper import table4, table5

pytestmark = pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")
SEEDS = (1, 2, 3)


@pytest.fixture(autouse=True)
def data(monkeypatch, tmp_path_factory):
    monkeypatch.setenv("ALBEDO_COSIM_DATA", str(ALBEDO_DATA))
    monkeypatch.setenv("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))


@pytest.fixture(scope="module")
def albedo_table(tmp_path_factory):
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    os.environ.setdefault("ALBEDO_COSIM_FMU_CACHE", str(tmp_path_factory.getbasetemp() / "fmu_cache"))
    return table4(SEEDS)


def test_table4_ar_estimate_beats_model4_by_the_papers_ratio(albedo_table):
    ar = albedo_table["AR Model"]["estimation"][0]
    model4_only = albedo_table["Model 4"]["model_only"][0]
    raw = albedo_table["raw measurement"]["estimation"][0]
    # the paper's ratio 0.0094 / 0.0277 = 0.34, and at most 0.6 of the raw measurement's own error
    assert ar <= 0.34 * model4_only, (ar, model4_only)
    assert ar <= 0.6 * raw, (ar, raw)


def test_table4_every_model_driven_filter_improves_on_its_model_where_the_model_is_poor(albedo_table):
    for i in (1, 4):                       # all-sky and 0.29 are far from the clear-sky reference
        row = albedo_table[f"Model {i}"]
        assert row["estimation"][0] < 0.5 * row["model_only"][0], (i, row)


@pytest.fixture(scope="module")
def attitude_table(tmp_path_factory):
    os.environ["ALBEDO_COSIM_DATA"] = str(ALBEDO_DATA)
    return table5(SEEDS, cases=[("tam_css", "model4", "ekf"), ("tam_css", "ar", "ekf"),
                                ("tam_css", "model4", "svd_ekf"), ("tam_css", "ar", "svd_ekf"),
                                ("css", "ar", "ekf")])


def test_table5_ekf_with_tam_and_css(attitude_table):
    assert attitude_table[("tam_css", "model4", "ekf")]["mean_deg"] <= 0.54
    assert attitude_table[("tam_css", "ar", "ekf")]["mean_deg"] <= 1.09


def test_table5_svd_aided_ekf_with_the_ar_model(attitude_table):
    assert attitude_table[("tam_css", "ar", "svd_ekf")]["mean_deg"] <= 1.45


def test_css_only_is_worse_and_mostly_about_the_sun_line(attitude_table):
    css = attitude_table[("css", "ar", "ekf")]
    both = attitude_table[("tam_css", "ar", "ekf")]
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
