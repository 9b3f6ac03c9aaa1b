"""Estimator settings that cannot work are refused at set-up: ``albedo-cosim run`` exits with 2
and one error line naming the parameters. The attitude filter's combinations are refused by the
scenario's validation (cosim.runtime.validate, before any FMU is instantiated: the line names
where each value came from); the AR estimator's at its initialisation."""

import os
import subprocess
import sys

import pytest

CASES = {
    "albedo in the model without the CSS": (
        "paper-attitude-model4", ["filter.sensors=tam", "filter.albedo_in_model=true"],
        ["albedo_in_model=true", "sensors='tam'", "--set filter.albedo_in_model=true"]),
    "the vector AR feeding the photodiode filter": (
        "paper-attitude-ar", ['ar.measurement="vector"'],
        ["css_measurement='photodiodes'", "ar.measurement='vector'", "I_albedo"]),
    "a damped trend an AR(1) cannot hold": (
        "paper-attitude-ar", ["ar.ar_order=1"], ["ar_order=1", "trend_tau"]),
    "no photodiode noise to weigh the CSS by": (
        "paper-attitude-model4", ["shared.css_noise_std=0.0"], ["css_noise_std=0"]),
    "a calibration the SVD cannot hold": (
        "paper-attitude-model4", ["filter.calibrate=\"full\"", "filter.method=\"svd\""],
        ["calibrate='full'", "method='svd'"]),
}
AT_INITIALISATION = {"a damped trend an AR(1) cannot hold"}


@pytest.mark.parametrize("case", list(CASES))
def test_an_invalid_combination_exits_2_with_one_line_naming_the_parameters(case, tmp_path,
                                                                           tmp_path_factory):
    scenario, sets, words = CASES[case]
    env = dict(os.environ, ALBEDO_COSIM_FMU_CACHE=str(tmp_path_factory.getbasetemp()
                                                      / "fmu_cache"))
    out = tmp_path / "run.mcap"
    args = [sys.executable, "-m", "cosim.cli", "run", scenario, "--out", str(out),
            "--stop-time", "10"]
    for text in sets:
        args += ["--set", text]
    done = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert done.returncode == 2, done.stderr
    assert len(errors) == 1 and errors[0].startswith("albedo-cosim run: error:"), done.stderr
    for word in words:
        assert word in errors[0], (word, errors[0])
    assert ("refused to initialise" in errors[0]) == (case in AT_INITIALISATION), errors[0]
    assert not out.exists()
