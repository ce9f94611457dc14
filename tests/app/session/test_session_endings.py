"""Every way a live session ends goes through one stop path and leaves summary.json saying so."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from app.session.eeg import SimulatedEEG
from app.session.live import run_session
from app.session.ports import SessionOutlets
from app.streams.clock import StreamClock
from app.synth.person import SimulatedSubject
from app.synth.subject import SubjectPublisher

pytestmark = pytest.mark.lsl


def _session(live_config, out: Path, drive=None, watchers_error_at: int | None = None):
    clock = StreamClock(8.0)
    config = live_config(seed=2, task={"calibration_moves": 200}, pacing={"lead_in": 0.5})
    prefix = config.streams.prefix
    person = SimulatedSubject(np.random.default_rng(1), n_channels=16, t0=clock.now())
    publisher = SubjectPublisher(config.streams.eeg, person.ch_names, 512.0, f"{prefix}-eeg")
    subject = SimulatedEEG(person, publisher)
    if watchers_error_at is not None:
        see = subject.see

        def see_then_interrupt(marker, t):
            see(marker, t)
            if marker.move_id == watchers_error_at:
                raise KeyboardInterrupt  # Ctrl-C arriving while the loop steps

        subject.see = see_then_interrupt
    outlets = SessionOutlets.from_config(config.streams)
    try:
        return run_session(
            config,
            mode="calibration",
            out=out,
            clock=clock,
            outlets=outlets,
            subject=subject,
            rng=np.random.default_rng(0),
            drive=drive,
        )
    finally:  # off the network now, even when a traceback keeps this frame alive
        outlets.close()
        publisher.close()


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _stop_after(seconds: float, reason: str):
    def drive(runner):
        timer = threading.Timer(seconds, runner.stop, args=(reason,))
        timer.start()
        try:
            runner.run()
        finally:
            timer.cancel()

    return drive


@pytest.mark.parametrize(("reason", "drained"), [("stopped", True), ("interrupted", False)])
def test_stop_reason_ends_the_session_and_the_summary_says_so(
    tmp_path: Path, source_id: str, reason: str, drained: bool, live_config
) -> None:
    import pyxdf

    out = tmp_path / reason
    result = _session(live_config, out, drive=_stop_after(1.5, reason))
    s = _summary(out)
    assert s["ending"] == reason and 0 < s["moves"] < 200
    assert s["unaccounted_moves"] == []
    reasons = set(s["undecoded_reasons"])
    # Stop lets the moves already shown end normally; an interruption closes them at once.
    assert reasons == {"no-decoder"} if drained else reasons <= {"no-decoder", reason}
    streams, _ = pyxdf.load_xdf(str(result.recording))
    moves = next(x for x in streams if x["info"]["name"][0].endswith("-moves"))
    assert len(moves["time_stamps"]) == s["moves"]


def test_ctrl_c_inside_the_loop_writes_the_summary_and_propagates(
    tmp_path: Path, source_id: str, live_config
) -> None:
    out = tmp_path / "ctrl-c"
    with pytest.raises(KeyboardInterrupt):
        _session(live_config, out, watchers_error_at=3)
    s = _summary(out)
    # Interrupted while move 3 was being shown: moves 0-2 are in the summary, all accounted.
    assert s["ending"] == "interrupted" and s["moves"] == 3 and s["unaccounted_moves"] == []


# A full disk mid-session (one line, summary "recording-failed" with the move, readable
# recording, agent log never cut mid-line) is the fault suite's "session-disk-full" row
# (tests/faults/cases.py): a real file-size limit on a session process. A session folder that
# already holds files (the /dev/full symlink this test used) is refused by design now.


def test_an_online_session_without_a_model_starts_untrained(
    tmp_path: Path, source_id: str, live_config
) -> None:
    clock = StreamClock(8.0)
    config = live_config(seed=4, task={"calibration_moves": 0}, pacing={"lead_in": 0.5})
    person = SimulatedSubject(np.random.default_rng(5), n_channels=16, t0=clock.now())
    publisher = SubjectPublisher(
        config.streams.eeg, person.ch_names, 512.0, f"{config.streams.prefix}-eeg"
    )
    outlets = SessionOutlets.from_config(config.streams)
    try:
        run_session(
            config, mode="online", out=tmp_path / "online", clock=clock, outlets=outlets,
            subject=SimulatedEEG(person, publisher), rng=np.random.default_rng(0),
            max_moves=24,
        )  # fmt: skip
    finally:
        outlets.close()
        publisher.close()
    s = _summary(tmp_path / "online")
    # every move watched, none decoded before the decoder's first fit (8 errors needed)
    assert s["moves"] == 24 and s["undecoded_reasons"] == {"untrained": 24}
    assert all(not r["adopted"] for r in s["decoder_refits"])
