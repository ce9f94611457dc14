"""Shared fixtures: headless Qt, unique LSL source ids, the shared real-data folder; no test
may leave an LSL outlet open; long tests are collected first."""

from __future__ import annotations

import gc
import os
import uuid
import weakref
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
# One BLAS / OpenMP thread per process, for this process and every command a test starts: the
# suite runs in pytest-xdist workers on few cores, where a second BLAS thread per worker only
# spins against the other workers (the same decoder tests took 2-5x the CPU seconds with two
# threads on a 2-core machine; docs/benchmarks.md, "The test suite").
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

# A liblsl config with ResolveScope = machine (a developer's private LSL session) finds only one
# process's streams; the command line replaces it by TTL-0 multicast (app.lsl_config). Do the
# same for the test process and the processes it starts, before liblsl reads its config.
from app import lsl_config, optional_imports

lsl_config.apply()
# As the command line does: pyRiemann and skops do not load PyTorch and Dask in a worker whose
# tests never use them (app.optional_imports).
optional_imports.install()

#: Real recordings live beside the checkout (never copied into the repo).
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session", autouse=True)
def _one_blas_thread():
    """The same limit at run time, for libraries loaded before the variables were set."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield


@pytest.fixture
def source_id(request: pytest.FixtureRequest) -> str:
    """A unique LSL ``source_id`` for this test, so parallel or stale streams never collide."""
    return f"errp-irl-test-{request.node.name}-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def shared_data() -> Path:
    """Path to ``../shared/data``; skips the test when the folder is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture
def rng():
    """A seeded ``numpy.random.Generator`` (tests pass randomness explicitly)."""
    import numpy as np

    return np.random.default_rng(12345)


# -- no test leaks an LSL outlet ------------------------------------------------------------
# An outlet a test forgets stays visible on the network and a later test's resolver may find
# it instead of its own stream ("no LSL stream found" failures in bursts). Every
# outlet this process makes is tracked weakly; one still alive after its test is an error of
# that test. Outlets made in child processes die with them.
_OUTLETS: weakref.WeakSet = weakref.WeakSet()


def _track_outlets() -> None:
    import pylsl

    init = pylsl.StreamOutlet.__init__
    if getattr(init, "_errp_irl_tracked", False):
        return

    def tracked_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        _OUTLETS.add(self)

    tracked_init._errp_irl_tracked = True  # type: ignore[attr-defined]
    pylsl.StreamOutlet.__init__ = tracked_init


_track_outlets()


def _outlet_names(outlets) -> list[str]:
    names = []
    for outlet in outlets:
        try:
            names.append(outlet.get_info().name())
        except Exception:  # a half-destroyed outlet: still counted
            names.append("?")
    return names


@pytest.fixture(autouse=True)
def _no_leaked_lsl_outlets():
    """Fail the test that leaves an LSL outlet alive (module-scoped fixtures excepted)."""
    before = {id(o) for o in list(_OUTLETS)}
    yield
    if not any(id(o) not in before for o in list(_OUTLETS)):
        return
    gc.collect()  # an outlet only held by a reference cycle is not a leak once collected
    leaked = [o for o in list(_OUTLETS) if id(o) not in before]
    if leaked:
        names = _outlet_names(leaked)
        pytest.fail(f"the test left {len(leaked)} LSL outlet(s) open: {', '.join(names)}")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Collect slow tests first (stable otherwise): under pytest-xdist the long real-time
    tests then overlap the many short ones instead of ending the run alone on one worker."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
