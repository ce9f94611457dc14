"""Killing the synthetic source mid-session pauses the agent, says so, and resumes."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from app.session.live import run_session
from app.session.ports import SessionOutlets
from app.streams.clock import StreamClock
from app.synth.subject import SyntheticSubject

# A real-time drill (a source killed and restarted, ~10 s): slow, out of the quick loop.
pytestmark = [pytest.mark.lsl, pytest.mark.slow]


def test_source_killed_mid_session_pauses_and_resumes(
    tmp_path: Path, source_id: str, live_config
) -> None:
    import pyxdf

    prefix = source_id.replace("_", "-")
    clock = StreamClock(4.0)
    # 16 moves of 1.5 s: the kill comes at move 8 (12 s in), so half the block runs after the
    # restart. The montage check at its shortest (2 s, not 10): it still passes before the
    # first move, and the drill is about what happens after it.
    config = live_config(
        seed=3, task={"calibration_moves": 16}, pacing={"lead_in": 1.0}, check={"seconds": 2.0}
    )

    def make_subject():
        return SyntheticSubject(
            np.random.default_rng(7),
            name=config.streams.eeg,
            clock=clock,
            moves_stream=config.streams.moves(),
            chunk_seconds=0.002,
            source_id=f"{prefix}-synth-eeg",
        )

    outlets = SessionOutlets.from_config(config.streams)
    subjects = [make_subject().start()]
    seen: dict[str, object] = {}
    recording = tmp_path / "calibration" / "recording.xdf"

    def drill() -> None:
        t0 = clock.now()
        clock.sleep_until(t0 + 12.0)  # a few moves in
        seen["killed_at"] = clock.now()
        subjects[0].stop()
        clock.sleep(6.0)
        # The recording made so far opens while the session is still running.
        streams_so_far, _ = pyxdf.load_xdf(str(recording))
        seen["eeg_samples_during_outage"] = max(
            len(s["time_stamps"]) for s in streams_so_far if s["info"]["type"][0] == "EEG"
        )
        subjects.append(make_subject().start())
        seen["restarted_at"] = clock.now()

    killer = threading.Thread(target=drill, daemon=True)
    try:
        result = run_session(
            config,
            mode="calibration",
            out=tmp_path / "calibration",
            clock=clock,
            outlets=outlets,
            truth_stream=subjects[0].truth_name,
            rng=np.random.default_rng(0),
            on_start=killer.start,
            max_timeline_seconds=200.0,
        )
    finally:
        killer.join(timeout=30)
        for s in subjects:
            s.stop()

    s = result.summary.to_dict()
    assert s["status"] == "finished" and s["ending"] == "calibration-done"
    # Told at once, and resumed when the stream came back.
    # A loaded machine can starve the 4x-speed subject into a short stall before the kill; such
    # a stall is reported and resumed too, but the kill is the one pause this test is about.
    assert all(p["resumed_at"] is not None for p in s["stream_pauses"])
    pauses = [p for p in s["stream_pauses"] if p["lost_at"] >= seen["killed_at"]]
    assert len(pauses) == 1
    assert seen["killed_at"] <= pauses[0]["lost_at"] < seen["killed_at"] + 4.0
    assert pauses[0]["resumed_at"] >= seen["restarted_at"]
    log = (tmp_path / "calibration" / "agent_log.jsonl").read_text()
    assert "agent paused" in log and "agent resumed" in log
    # No move was shown while the stream was lost, and every move is accounted for.
    times = [r.marker_time for r in result.core.records()]
    assert not any(pauses[0]["lost_at"] < t < pauses[0]["resumed_at"] for t in times)
    assert s["moves"] == 16 and s["unaccounted_moves"] == []
    # The partial recording was readable mid-session, the final one holds both halves.
    assert seen["eeg_samples_during_outage"] > 512 * 5
    final, _ = pyxdf.load_xdf(str(recording))
    eeg = next(x for x in final if x["info"]["type"][0] == "EEG")
    ts = eeg["time_stamps"]
    assert ts[0] < seen["killed_at"] and ts[-1] > seen["restarted_at"]
