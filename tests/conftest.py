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

