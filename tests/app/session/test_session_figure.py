"""session.png: a calibration block without a decoder shows its labels, never empty panels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agent.demonstrations import load_trajectory
from agent.gridworld import GridWorld
from app.session.core import Pacing, SessionCore
from app.session.planners import CalibrationPlanner
from app.session.summary import plot_session


def _run(rng: np.random.Generator, decoder: bool) -> SessionCore:
    world = GridWorld()
    demo = load_trajectory(1, world)
    planner = CalibrationPlanner(world, list(demo.pairs), 30, 6, rng)
    now = {"t": 0.0}
    core = SessionCore(
        world,
        planner,
        Pacing(lead_in=0.0, expect_decisions=decoder),
        lambda marker: now["t"],
        mode="calibration",
    )
    core.start(0.0)
    while not core.finished:
        core.tick(now["t"])
        if decoder:
            for rec in core.records():
                if not rec.resolved and now["t"] >= rec.window_end + 0.01:
                    core.deliver(rec.move_id, 0.8 if rec.scripted_error else 0.2, now["t"])
        now["t"] = round(now["t"] + 0.01, 6)
    return core


def test_block_without_decoder_draws_labels(tmp_path: Path, rng: np.random.Generator) -> None:
    core = _run(rng, decoder=False)
    titles = plot_session(core, tmp_path / "session.png")
    n_err = sum(r.scripted_error for r in core.records())
    assert titles == [f"calibration labels: {n_err} error, {30 - n_err} correct (no decoder)"]
    assert (tmp_path / "session.png").stat().st_size > 0


def test_decoded_block_draws_p_error_and_latency(tmp_path: Path, rng: np.random.Generator) -> None:
    titles = plot_session(_run(rng, decoder=True), tmp_path / "session.png")
    assert titles == ["P(error) per move", "window end -> decision at the agent"]
