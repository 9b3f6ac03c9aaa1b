"""The command line: Scenario 1 sweeps (Fig. 14, 15) and the data catalogue commands."""

import csv
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import ALBEDO_DATA

pytestmark = pytest.mark.skipif(not ALBEDO_DATA.is_dir(), reason="../shared/data/albedo not found")


def _cli(*args, env_extra=None, cwd=None):
    env = dict(os.environ, ALBEDO_COSIM_DATA=str(ALBEDO_DATA))
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=600)


def _read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_longitude_sweep_writes_fig15_and_prints_the_std_beside_the_paper(tmp_path):
    run = _cli("sweep", "longitude", "--out", str(tmp_path))
    assert run.returncode == 0, run.stderr
    assert "latitude   clear: ours  paper" in run.stdout
    assert " 0.018 " in run.stdout and " 0.004 " in run.stdout    # the paper's column
    header, rows = _read_csv(tmp_path / "fig15_longitude.csv")
    assert header[0] == "lon_deg" and len(header) == 11 and rows.shape == (361, 11)
    assert np.all(rows[:, 1:] > 0.0)
    # the std printed for 0 deg, clear sky, is the std of that CSV column
    line = [ln for ln in run.stdout.splitlines() if ln.strip().startswith("+0 ")][0]
    assert abs(float(line.split()[1]) - rows[:, 3].std()) < 1e-4
    assert (tmp_path / "fig15_longitude.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_altitude_sweep_writes_fig14_and_falls_off_with_altitude(tmp_path):
    run = _cli("sweep", "altitude", "--out", str(tmp_path))
    assert run.returncode == 0, run.stderr
    header, rows = _read_csv(tmp_path / "fig14_altitude.csv")
    assert header[0] == "alt_km" and rows[0, 0] == 500 and rows[-1, 0] == 20000
    clear = rows[:, 1:5]
    assert np.all(clear[-1] < 0.15 * clear[0])                    # inverse square far out
    assert np.all(np.diff(clear[10:], axis=0) < 0)               # monotonic above 1500 km
    assert (tmp_path / "fig14_altitude.png").read_bytes()[:4] == b"\x89PNG"


def test_sweep_without_data_uses_the_embedded_tables_and_says_so(tmp_path):
    (tmp_path / "empty").mkdir()                  # a data folder without the maps
    run = _cli("sweep", "altitude", "--out", str(tmp_path),
               env_extra={"ALBEDO_COSIM_DATA": str(tmp_path / "empty"),
                          "XDG_DATA_HOME": str(tmp_path / "xdg")})
    assert run.returncode == 0, run.stderr
    assert "using the embedded Table 1 lookup" in run.stderr
    assert "Table 2 lookup" in run.stdout


def test_data_list_and_fetch(tmp_path):
    run = _cli("data", "list", env_extra={"XDG_DATA_HOME": str(tmp_path)})
    assert run.returncode == 0 and "Earth_ALB_2018_CERES_Clear_1x1.csv" in run.stdout
    assert str(ALBEDO_DATA) in run.stdout
    env = {"ALBEDO_COSIM_DATA": "", "XDG_DATA_HOME": str(tmp_path),
           "ALBEDO_COSIM_DATA_URL": ALBEDO_DATA.as_uri()}
    run = _cli("data", "fetch", "Mars_ALB_TES_1x1.csv", env_extra=env)
    assert run.returncode == 0, run.stderr
    assert "SHA-256 verified" in run.stdout
    assert (tmp_path / "albedo-cosim" / "albedo" / "Mars_ALB_TES_1x1.csv").is_file()
    run = _cli("data", "fetch", "Venus.csv", env_extra=env)
    assert run.returncode == 2 and "unknown albedo map 'Venus.csv'" in run.stderr
