"""The README's commands and examples are true: each shown output is what the code prints."""

import os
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
    assert "pip install" in main_job and "albedo-cosim run paper-attitude-ar" in main_job
    assert tests.endswith("python -m pytest")
    assert tests in (ROOT / ".ci" / "run").read_text()


def test_main_job_prints_what_the_readme_shows(tmp_path, tmp_path_factory):
    command = _blocks("bash")[0].strip().splitlines()[0]
    args = command.split(".venv/bin/albedo-cosim ", 1)[1].split()
    env = {k: v for k, v in os.environ.items() if k != "ALBEDO_COSIM_DATA"}
    env["XDG_DATA_HOME"] = str(tmp_path / "no-data")          # the embedded default map
    env["ALBEDO_COSIM_FMU_CACHE"] = str(tmp_path_factory.getbasetemp() / "fmu_cache")
    run = subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == _blocks("text")[0].strip(), run.stdout
    assert "embedded" in run.stderr


def test_the_readme_is_short_and_shows_only_the_main_jobs_output():
    assert len(README.splitlines()) <= 200
    assert len(_blocks("text")) == 1 and not _blocks("python"), "output belongs in docs/"
