"""The paper-level tests need the public albedo maps of ``../shared/data/albedo``. Where they are
missing such a test is skipped on a developer's machine, and fails in CI: ``.ci/run`` sets
``ALBEDO_COSIM_REQUIRE_DATA=1``, so that a CI run without the data cannot pass by skipping."""

import os

import pytest

from conftest import ALBEDO_DATA

REQUIRED = os.environ.get("ALBEDO_COSIM_REQUIRE_DATA") == "1"
MISSING = f"the albedo maps are not at {ALBEDO_DATA} (../shared/data/albedo)"


def require_albedo_data():
    """ALBEDO_DATA if it is there; else skip the test, or fail it in CI."""
    if ALBEDO_DATA.is_dir():
        return ALBEDO_DATA
    if REQUIRED:
        pytest.fail(MISSING + "; CI needs them (ALBEDO_COSIM_REQUIRE_DATA=1)", pytrace=False)
    pytest.skip(MISSING)


@pytest.fixture
def albedo_data():
    """The albedo maps' folder (see :func:`require_albedo_data`)."""
    return require_albedo_data()
