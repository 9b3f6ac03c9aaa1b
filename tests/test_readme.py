"""The README's commands and its first example are true."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def test_readme_starts_with_the_two_commands_and_ci_runs_the_test_command():
    commands = _blocks("bash")[0].strip().splitlines()
    assert len(commands) == 2
    main_job, tests = commands
    assert "pip install" in main_job and "examples/paper_orbit_truth.py" in main_job
    assert tests.endswith("python -m pytest")
    assert tests in (ROOT / ".ci" / "run").read_text()


def test_first_example_prints_what_the_readme_shows(fmu_dir, tmp_path):
    code = _blocks("python")[0]
    expected = _blocks("text")[1].strip()
    (tmp_path / "build").mkdir()
    (tmp_path / "build" / "fmus").symlink_to(fmu_dir)
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == expected, run.stdout


def test_main_job_prints_what_the_readme_shows(fmu_dir):
    expected = _blocks("text")[0].strip()
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "paper_orbit_truth.py"),
                          "--fmus", str(fmu_dir)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == expected, run.stdout


def test_albedo_example_prints_what_the_readme_shows():
    from conftest import ALBEDO_DATA
    import os
    code = _blocks("python")[1]
    expected = _blocks("text")[2].strip()
    env = dict(os.environ, ALBEDO_COSIM_DATA=str(ALBEDO_DATA))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == expected, run.stdout
