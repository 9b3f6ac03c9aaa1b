"""Shared fixtures: FMUs built once per test session with the project's own build command."""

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


