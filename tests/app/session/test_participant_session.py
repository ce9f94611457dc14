"""A whole online session with the participant window (offscreen): frame-locked markers, a
participant view without decoder output, placements between rollouts, a break."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6")

from agent.gridworld import GridWorld
from app.session.live import run_session
from app.session.ports import SessionOutlets
from app.session.state import GridGeometry
from app.streams.clock import StreamClock
from app.streams.markers import parse_move

# A real-time session over LSL with both windows (~15 s): slow, out of the quick loop.
pytestmark = [pytest.mark.gui, pytest.mark.lsl, pytest.mark.slow]

OFFSET_MS = 7.5


def _grey(img) -> bool:
    from PySide6 import QtGui

    img = img.convertToFormat(QtGui.QImage.Format.Format_RGB32)
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
    px = arr[:, : img.width() * 4].reshape(img.height(), img.width(), 4)[..., :3].astype(int)
    return bool(np.all(px[..., 0] == px[..., 1]) and np.all(px[..., 1] == px[..., 2]))


def test_online_session_with_participant_window(
    tmp_path: Path, source_id: str, caplog: pytest.LogCaptureFixture, live_config
) -> None:
    import logging

    import pyxdf
    from PySide6 import QtCore

    from app.gui.participant import open_participant
    from app.gui.qt_loop import drive_in_window
    from app.gui.window import SessionWindow, ensure_app
    from app.session.eeg import SimulatedEEG
    from app.synth.person import SimulatedSubject
    from app.synth.signal import simulate_calibration_raw
    from app.synth.subject import SubjectPublisher
    from decoder.calibration import calibrate

    # 16 channels (the synthetic cap's smallest): the model's CV costs a third of 32 channels'.
    raw = simulate_calibration_raw(240.0, np.random.default_rng(3), n_channels=16, snr=2.0)
    # No permutation test: this test is about the display, not about the model's significance.
    model, _ = calibrate([raw], "error", "correct", classifier="lda", n_permutations=0)
    prefix = source_id.replace("_", "-")
    config = live_config(
        seed=1,
        pacing={"lead_in": 0.5, "iteration_pause": 0.5},
        irl={"max_rollout_moves": 4, "max_iterations": 12},
        display={"offset_ms": OFFSET_MS, "photodiode": True},
    )
    clock = StreamClock(4.0)
    person = SimulatedSubject(np.random.default_rng(5), n_channels=16, t0=clock.now(), snr=2.0)
    publisher = SubjectPublisher(config.streams.eeg, person.ch_names, person.sfreq, f"{prefix}-e")
    subject = SimulatedEEG(person, publisher)

    ensure_app()
    w = GridWorld()
    participant = open_participant(config.display, GridGeometry.of(w))
    console = SessionWindow(None)
    console.show()
    seen = {"runner": None, "grey": [], "paused_scene": False, "paused_at": None}

    def drive(runner) -> None:
        seen["runner"] = runner
        drive_in_window(runner, console, participant=participant)

    def watch() -> None:
        runner = seen["runner"]
        if runner is None:
            return
        seen["grey"].append(_grey(participant.grabWindow()))
        n = len(runner.core.moves)
        if seen["paused_at"] is None and n >= 5:
            seen["paused_at"] = clock.now()
            runner.pause(True)  # the operator takes a break
        elif seen["paused_at"] is not None and participant.scene.paused:
            seen["paused_scene"] = True
            if clock.now() > seen["paused_at"] + 3.0:
                runner.pause(False)

    poll = QtCore.QTimer()
    poll.setInterval(150)
    poll.timeout.connect(watch)
    poll.start()
    caplog.set_level(logging.INFO, logger="app.session")
    try:
        result = run_session(
            config,
            mode="online",
            out=tmp_path / "online",
            clock=clock,
            outlets=SessionOutlets.from_config(config.streams),
            model=model,
            subject=subject,
            drive=drive,
            rng=np.random.default_rng(0),
            max_moves=12,
            participant=participant,
        )
    finally:
        poll.stop()
        console.grab().save(str(tmp_path / "console.png"))
        participant.grabWindow().save(str(tmp_path / "participant.png"))
        console.close()
        participant.close_for_good()

    link = seen["runner"].loop.presenter
    frames = dict(participant.frames)
    frame_times = set(frames.values())
    records = {r.move_id: r for r in result.core.records()}
    assert len(link.presented) == len(records) == 12
    assert participant.missed == 0, (participant.missed, participant.frames, link.presented)
    for move_id, presented, stamp in link.presented:
        assert presented in frame_times  # the time of a frame swap, read in its signal
        assert stamp == presented + OFFSET_MS / 1000.0  # + the display offset, nothing else
        assert records[move_id].marker_time == stamp  # the core paces the epoch from it
    assert participant.missed == 0

    # The recording holds the same marker times, placements and the break.
    streams, _ = pyxdf.load_xdf(
        str(result.recording), synchronize_clocks=False, dejitter_timestamps=False
    )
    moves = next(s for s in streams if s["info"]["name"][0] == config.streams.moves())
    texts = [v[0] for v in moves["time_series"]]
    recorded = {
        parse_move(t).move_id: ts
        for t, ts in zip(texts, moves["time_stamps"], strict=True)
        if parse_move(t) is not None
    }
    for move_id, _, stamp in link.presented:
        assert recorded[move_id] == pytest.approx(stamp, abs=1e-6)
    assert sum('"placement"' in t for t in texts) == link.placements >= 1
    assert '{"event":"pause"}' in texts and '{"event":"resume"}' in texts
    assert seen["paused_scene"]

    # The console showed decisions; the participant never saw any colour.
    assert result.summary.to_dict()["decoded_moves"] > 0
    assert seen["grey"] and all(seen["grey"])
    assert result.summary.to_dict()["display"]["frame_locked_moves"] == 12
    # A headless operator hears of every IRL iteration and of every tenth move.
    assert "IRL iteration 1: t = " in caplog.text
    assert "move 10 shown (online)" in caplog.text
