"""Shared fixtures: headless Qt, unique LSL source ids, the shared real-data folder."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

# A liblsl config with ResolveScope = machine (a developer's private LSL session) finds only one
# process's streams; the command line replaces it by TTL-0 multicast (app.lsl_config). Do the
# same for the test process and the processes it starts, before liblsl reads its config.
from app import lsl_config

lsl_config.apply()

#: Real recordings live beside the checkout (never copied into the repo).
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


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
