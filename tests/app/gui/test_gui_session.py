"""The window over a live session: Start begins it, the grid and traces fill as moves come."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6")

from app.config import SessionConfig
from app.session.live import run_session
from app.session.ports import SessionOutlets
from app.streams.clock import StreamClock
from app.synth.subject import SyntheticSubject

# A real-time session over LSL in a Qt window (~10 s): slow, out of the quick loop.
pytestmark = [pytest.mark.gui, pytest.mark.lsl, pytest.mark.slow]


def test_live_window_waits_for_start_and_draws(tmp_path: Path, source_id: str) -> None:
    from PySide6 import QtCore

    from app.gui.qt_loop import drive_in_window
    from app.gui.window import SessionWindow, ensure_app

    app = ensure_app()
    prefix = source_id.replace("_", "-")
    clock = StreamClock(4.0)
    config = SessionConfig(seed=1)
    config = replace(
        config,
        streams=replace(config.streams, prefix=prefix, eeg=f"{prefix}-synth"),
        task=replace(config.task, calibration_moves=8, calibration_errors=2),
        pacing=replace(config.pacing, lead_in=0.5),
        check=replace(config.check, seconds=2.0),  # the shortest montage check before Start
    )
    subject = SyntheticSubject(
        np.random.default_rng(2),
        name=config.streams.eeg,
        clock=clock,
        moves_stream=config.streams.moves(),
        chunk_seconds=0.002,
        source_id=f"{prefix}-eeg",
    ).start()
    window = SessionWindow(None)
    window.show()
    seen: dict[str, object] = {}

    def watch() -> None:
        # Driven by the window's own refreshes: press Start once the idle session is shown,
        # take a screenshot once a few moves were drawn.
        snap = window._last
        if snap is None:
            return
        if "status_before_start" not in seen and "press Start" in window.status_label.text():
            seen["status_before_start"] = window.status_label.text()
            seen["moves_before_start"] = len(snap.moves)
            window.start_button.click()
        elif "png" not in seen and len(snap.moves) >= 4 and window._scope_curves:
            seen["png"] = tmp_path / "live.png"
            window.grab().save(str(seen["png"]))
            seen["scope_points"] = window._scope_curves[0].getData()[0].size

    poll = QtCore.QTimer()
    poll.setInterval(50)
    poll.timeout.connect(watch)
    poll.start()
    try:
        result = run_session(
            config,
            mode="calibration",
            out=tmp_path / "cal",
            clock=clock,
            outlets=SessionOutlets.from_config(config.streams),
            truth_stream=subject.truth_name,
            drive=lambda runner: drive_in_window(runner, window, wait_for_start=True),
            rng=np.random.default_rng(0),
        )
    finally:
        poll.stop()
        subject.stop()
        window.close()
        app.processEvents()

    assert "press Start" in str(seen["status_before_start"])
    assert seen["moves_before_start"] == 0
    assert (
        result.summary.to_dict()["moves"] == 8
        and result.summary.to_dict()["unaccounted_moves"] == []
    )
    assert seen["scope_points"] > 100  # the EEG scope was drawing the live stream
    assert len(window._moves_scatter.data) == len(result.core.snapshot().latest_by_state_action())
    assert Path(seen["png"]).stat().st_size > 10_000
