"""An online session whose decisions come from a decoder in another process (``[decoder]
remote = true``): the session reads its ErrP stream, never its own outlet of the same name, and
records the stream it read."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pylsl
import pytest

from app.session.eeg import SimulatedEEG
from app.session.live import run_session
from app.session.ports import SessionOutlets
from app.streams.clock import StreamClock
from app.streams.info import errp_info
from app.streams.markers import ERRP_TYPE, MARKER_TYPE, parse_move
from app.synth.person import SimulatedSubject
from app.synth.subject import SubjectPublisher

pytestmark = pytest.mark.lsl

#: What the other decoder answers for every move: "correct", with a p_error no in-process
#: decoder of this test's model would produce for every move alike.
P_ERROR = 0.125


def _other_decoder(errp_name: str, moves_name: str, source_id: str, stop: threading.Event):
    """A decoder in "another process": its own ErrP outlet, answering each move it hears on
    the session's moves stream with ``[move_id, P_ERROR]``. Returns the thread, the ids
    answered and the outlet."""
    outlet = pylsl.StreamOutlet(errp_info(errp_name, source_id))
    answered: list[int] = []

    def run() -> None:
        inlet = None
        while not stop.is_set() and inlet is None:  # the moves stream comes with the session
            found = pylsl.resolve_bypred(f"name='{moves_name}' and type='{MARKER_TYPE}'", 1, 0.2)
            if found:
                inlet = pylsl.StreamInlet(found[0])
        while not stop.is_set() and inlet is not None:
            sample, _ = inlet.pull_sample(timeout=0.1)
            move = parse_move(sample[0]) if sample else None
            if move is not None:
                outlet.push_sample([float(move.move_id), P_ERROR])
                answered.append(move.move_id)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread, answered, outlet


def test_an_online_session_reads_and_records_the_other_decoders_stream(
    tmp_path: Path, source_id: str, live_config
) -> None:
    import pyxdf

    from app.synth.signal import simulate_calibration_raw
    from decoder.calibration import calibrate

    # The model is only the session's belief about its decoder here (its operating point):
    # the decisions are the other decoder's.
    raw = simulate_calibration_raw(90.0, np.random.default_rng(3), n_channels=16, snr=2.0)
    model, _ = calibrate([raw], "error", "correct", classifier="lda", n_permutations=0)
    config = live_config(seed=1, decoder={"remote": True}, pacing={"lead_in": 0.5})
    clock = StreamClock(4.0)
    person = SimulatedSubject(np.random.default_rng(5), n_channels=16, t0=clock.now())
    publisher = SubjectPublisher(config.streams.eeg, person.ch_names, person.sfreq, source_id)
    remote_id = f"other-decoder-{source_id}"
    stop = threading.Event()
    thread, answered, outlet = _other_decoder(
        config.streams.errp(), config.streams.moves(), remote_id, stop
    )
    outlets = SessionOutlets.from_config(config.streams)
    try:
        result = run_session(
            config, mode="online", out=tmp_path / "online", clock=clock, outlets=outlets,
            model=model, subject=SimulatedEEG(person, publisher), rng=np.random.default_rng(0),
            max_moves=10,
        )  # fmt: skip
    finally:
        stop.set()
        thread.join(5)
        outlets.close()
        publisher.close()
        del outlet

    summary = json.loads((tmp_path / "online" / "summary.json").read_text())
    records = result.core.records()
    assert summary["moves"] == len(records) == 10
    # every decision is the other decoder's answer
    decided = [r for r in records if r.p_error is not None]
    assert summary["decoded_moves"] == len(decided) >= 8
    assert {r.p_error for r in decided} == {P_ERROR}
    assert {r.move_id for r in decided} <= set(answered)
    # the recording holds the stream the session read (by its source id), and no ErrP stream
    # of the session's own: its outlet of the same name carried nothing
    streams, _header = pyxdf.load_xdf(str(tmp_path / "online" / "recording.xdf"))
    errp = [s for s in streams if s["info"]["type"][0] == ERRP_TYPE]
    assert [s["info"]["source_id"][0] for s in errp] == [remote_id]
    ids = np.asarray(errp[0]["time_series"])[:, 0].astype(int)
    assert {r.move_id for r in decided} <= set(ids.tolist())
    assert np.all(np.asarray(errp[0]["time_series"])[:, 1] == P_ERROR)
