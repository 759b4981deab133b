"""Shared fixtures. Tests that need ../shared/data FAIL (not skip) when CI=true and the data is missing."""
from __future__ import annotations

import gc
import os

# One BLAS thread for the suite and the CLI processes it starts (unless the caller set it): its matrices are small
# (at most 57×57 systems, SVDs of 100×900 trajectory matrices) and on 2 shared cores OpenBLAS's threads spin against
# the test process and the other jobs — measured at load 8: three SSA filters of 1000 samples, 1.62 s of CPU with
# OpenBLAS's default threads, 0.025 s with one. Set before NumPy is first imported (pytest's own plugins do not).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest

from hypothesis import settings

from _tiers import FAST_MAX_EXAMPLES, SLOW_ELSEWHERE

# `make test-fast` runs with --hypothesis-profile=fast (see tests/_tiers.py); `make test` keeps the default profile.
settings.register_profile("fast", max_examples=FAST_MAX_EXAMPLES, deadline=None)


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


@pytest.fixture(scope="session")
def native_kernel():
    """The native kernel is built (at install, or ``python -m biodyn.engines._native.build``); FAILS under CI=true when
    it is not."""
    from biodyn.engines._native import kernel_status

    ok, why = kernel_status()
    if not ok:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true and the native kernel is not usable: {why}")
        pytest.skip(f"native kernel not usable: {why}")
    return why


@pytest.fixture
def rng():
    return np.random.default_rng(20021)


@pytest.fixture
def random_planar_model():
    """Factory ``make(rng, n)`` of a random feet + n-link planar chain (biodyn.models.planar)."""
    from biodyn.models.planar import FootSegment, PlanarChainModel

    def make(rng, n):
        return PlanarChainModel(lengths=rng.uniform(0.2, 1.0, n), masses=rng.uniform(2, 40, n),
                                com_distances=rng.uniform(0.05, 0.6, n), inertias=rng.uniform(0.05, 3.0, n),
                                foot=FootSegment(height=0.07, ankle_x=0.12, com_x=0.05, mass=2.0), gravity=9.81)
    return make


# --- tiers: `make test` runs everything, `make test-fast` (`-m "not slow"`) the unit, property, small-integration tests
@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark `slow` the tests named in SLOW_ELSEWHERE (before `-m` deselects)."""
    for item in items:
        names = SLOW_ELSEWHERE.get(item.path.name)
        if names and ("*" in names or item.name in names or getattr(item, "originalname", None) in names):
            item.add_marker(pytest.mark.slow)
    if config.pluginmanager.hasplugin("xdist"):
        _group_module_fixture_users(items)


def _group_module_fixture_users(items):
    """Put the tests of a file that share a module- or class-scoped fixture in one pytest-xdist group (the file's
    path): under `--dist loadgroup` they run on one worker, which builds the fixture once, while the file's other
    tests go to whichever worker is free. Without `--dist loadgroup` the marker changes nothing."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        for name in info.names_closure:
            defs = info.name2fixturedefs.get(name)
            if defs and defs[-1].scope in ("module", "class"):
                item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
                break


def pytest_collection_finish(session):
    """Move what collection built (the imported modules, the test items) to the garbage collector's permanent
    generation: every full collection of the session otherwise re-traverses those objects — measured on the fast tier
    (2 shared cores, load 6): 7.2 s in the cyclic GC (5.7 s in its 24 full collections), 3.2 s after the freeze,
    57 s → 51 s of CPU. No test's data is frozen (fixtures are built after collection)."""
    gc.collect()
    gc.freeze()
