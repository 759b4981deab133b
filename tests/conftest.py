"""Shared fixtures. Tests that need ../shared/data FAIL (not skip) when CI=true and the data is missing."""
from __future__ import annotations

import os

import numpy as np
import pytest


@pytest.fixture(scope="session")
def shared_data():
    """Path of the shared data folder (BIODYN_DATA or ../shared/data)."""
    from biodyn.datasets import data_dir
    from biodyn.errors import DataNotFoundError

    try:
        return data_dir()
    except DataNotFoundError as exc:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true and the shared data is missing: {exc}")
        pytest.skip(f"shared data not available (set BIODYN_DATA): {exc}")


@pytest.fixture
def rng():
    return np.random.default_rng(20021)
