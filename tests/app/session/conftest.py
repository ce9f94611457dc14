"""Factories for session set-ups, shared by the session tests instead of copied in each."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import pytest

from app.config import SessionConfig, synthetic_defaults


def configured(config: SessionConfig | None = None, **changes: Any) -> SessionConfig:
    """``config`` (default: all defaults) with top-level keys and whole sections' keys
    replaced: ``configured(seed=3, task={"calibration_moves": 40})``."""
    config = config or SessionConfig()
    top = {k: v for k, v in changes.items() if not isinstance(v, dict)}
    sections = {
        name: replace(getattr(config, name), **values)
        for name, values in changes.items()
        if isinstance(values, dict)
    }
    return replace(config, **top, **sections)


@pytest.fixture
def offline_config() -> Callable[..., SessionConfig]:
    """A closed-loop run's config on the synthetic subject (its defaults, as ``simulate
    --task closed-loop``), without the calibration's permutation test: it redoes the whole
    cross-validated selection 20 times (~85 % of a run's CPU) for a p-value no part of the
    closed loop reads. ``offline_config(seed, irl={...})``."""

    def make(seed: int = 0, **changes: Any) -> SessionConfig:
        base = configured(synthetic_defaults(SessionConfig()), seed=seed)
        base = configured(base, decoder={"permutations": 0})
        return configured(base, **changes)

    return make


@pytest.fixture
def live_config(source_id: str) -> Callable[..., SessionConfig]:
    """A real-time session's config on the in-process synthetic subject, its stream names
    unique to the test (``source_id``). ``live_config(task={...}, pacing={...})``."""
    prefix = source_id.replace("_", "-")

    def make(**changes: Any) -> SessionConfig:
        streams = {"prefix": prefix, "eeg": f"{prefix}-synth", **changes.pop("streams", {})}
        return configured(SessionConfig(), streams=streams, **changes)

    return make
