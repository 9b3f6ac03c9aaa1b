"""Shared fixtures: FMUs built once per test session with the project's own build command.

A process that has hosted pythonfmu FMUs can abort at interpreter exit inside the FMU binary's
finalizer (FMI-NOTES.md). So that pytest's exit status never depends on that, the session ends
with ``os._exit(status)`` after every report has been written and flushed.
"""

import os
import sys
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
ALBEDO_DATA = SHARED / "data" / "albedo"


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Folder holding every FMU of the project, built by ``cosim.runtime.build.build_all``."""
    from cosim.runtime.build import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory):
    """Folder holding every FMU of the project as FMI 3.0 FMUs (``build_all(fmi_version=3)``)."""
    from cosim.runtime.build import build_all

    out = tmp_path_factory.mktemp("fmus3")
    build_all(out, fmi_version=3)
    return out


def wait_for_size(path, size, proc, timeout=180):
    """Wait until the file ``path`` holds more than ``size`` bytes, while the process ``proc``
    (a Popen) runs; AssertionError if it ends first or the file does not grow."""
    import time

    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.stat().st_size > size:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the run ended early: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError(f"{path} did not grow")


_exit_status = {}


def pytest_sessionfinish(session, exitstatus):
    _exit_status["status"] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if "status" in _exit_status and os.environ.get("ALBEDO_COSIM_NORMAL_EXIT") != "1":
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status["status"])
