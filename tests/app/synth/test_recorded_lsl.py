"""The recorded subject on LSL (``errp-irl synth --subject-recordings``): a move heard on the
agent's moves stream plays a real epoch of its class, from the pool its phase names, into the
recording's real background, and a listener receives exactly those samples."""

from __future__ import annotations

import time

import numpy as np
import pylsl
import pytest
from waiting import wait_until

from agent.gridworld import GridWorld
from app.streams.info import marker_info
from app.streams.markers import MoveMarker, format_move
from app.streams.receivers import StreamReceiver
from app.synth.recorded import RecordedSubject
from app.synth.signal import simulate_calibration_raw
from app.synth.subject import SyntheticSubject

pytestmark = pytest.mark.lsl

SFREQ = 256.0


@pytest.fixture(scope="module")
def recording():
    return simulate_calibration_raw(
        200.0, np.random.default_rng(5), n_channels=16, sfreq=SFREQ, snr=2.0
    )


def _received_epoch(eeg: StreamReceiver, stamp: float, n: int) -> np.ndarray:
    """The ``n`` received samples from the one stamped ``stamp`` (channels as rows)."""
    data, ts = eeg.get_data(30.0)
    at = int(np.argmin(np.abs(ts - stamp)))
    assert abs(ts[at] - stamp) < 0.5 / SFREQ and at + n <= ts.size
    return data[:, at : at + n]


def test_moves_play_real_epochs_of_their_pool_over_lsl(recording, source_id):
    world = GridWorld()
    person = RecordedSubject([recording], "error", "correct", np.random.default_rng(3))
    source = recording.get_data(picks=person.ch_names) * 1e6
    expected = {
        "calibration": person.pools["calibration"].epochs,
        "online": person.pools["online"].epochs,
    }
    moves_name = f"moves-{source_id[-8:]}"
    outlet = pylsl.StreamOutlet(marker_info(moves_name, f"{source_id}-moves"))
    subject = SyntheticSubject(
        np.random.default_rng(0),
        name=f"rec-{source_id[-8:]}",
        source_id=source_id,
        moves_stream=moves_name,
        person=person,
    )
    assert subject.sfreq == SFREQ and subject.ch_names == person.ch_names
    n = int(0.6 * SFREQ)
    with subject:
        assert subject.connected_to_agent.wait(10.0)
        with StreamReceiver(source_id=source_id, bufsize=30.0) as eeg:
            assert wait_until(outlet.have_consumers, 5.0)
            s, a = world.start_state, 0
            x, y = world.coords(s)
            plan = []
            for move_id, phase in enumerate(("calibration", "online", "online")):
                # stamped ahead of the stream, as a display's flip is: the epoch's lead plays
                stamp = pylsl.local_clock() + 0.4
                marker = MoveMarker(move_id, s, a, x, y, phase=phase)
                outlet.push_sample([format_move(marker)], stamp)
                plan.append((phase, stamp))
                time.sleep(1.2)
            assert wait_until(lambda: len(subject.truth) == len(plan), 5.0)
            assert eeg.wait_for_samples(int((plan[-1][1] - plan[0][1] + 1.5) * SFREQ), 10.0)
            got = [_received_epoch(eeg, stamp, n) for _, stamp in plan]
    error = subject.truth[0].error
    assert all(e.error == error for e in subject.truth)  # the same move each time
    taken = {"calibration": 0, "online": 0}
    for (phase, _), received in zip(plan, got, strict=True):
        _, marker = expected[phase][error][taken[phase]]
        taken[phase] += 1
        want = source[:, marker : marker + n].astype(np.float32)
        np.testing.assert_allclose(received, want, rtol=1e-6, atol=1e-3)
    pools = person.pool_summary()
    played = "played_error" if error else "played_correct"
    assert pools["calibration"][played] == 1 and pools["online"][played] == 2


def test_synth_command_refuses_synthetic_flags_with_recordings(tmp_path, capsys):
    from app.cli import main

    path = tmp_path / "r_raw.fif"
    simulate_calibration_raw(30.0, np.random.default_rng(1), n_channels=16, sfreq=SFREQ).save(
        path, verbose="error"
    )
    base = ["synth", "--duration", "1", "--subject-recordings", str(path)]
    assert main([*base, "--error-marker", "error", "--correct-marker", "correct",
                 "--channels", "16"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert "--channels: the synthetic subject's" in err and "\n" not in err
    assert main(base) == 2
    assert "needs --error-marker M and --correct-marker M" in capsys.readouterr().err
    assert main(["synth", "--duration", "1", "--error-marker", "2"]) == 2
    assert "go with --subject-recordings" in capsys.readouterr().err


def test_synth_command_streams_a_recording_open_loop(tmp_path, capsys, source_id):
    from app.cli import main

    path = tmp_path / "r_raw.fif"
    simulate_calibration_raw(120.0, np.random.default_rng(2), n_channels=16, sfreq=SFREQ).save(
        path, verbose="error"
    )
    argv = ["synth", "--open-loop", "--duration", "4", "--clock-speed", "4",
            "--source-id", source_id, "--subject-recordings", str(path),
            "--error-marker", "error", "--correct-marker", "correct"]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "recorded subject, 16 ch @ 256 Hz, open loop" in err
    assert f"pushed {4 * 256 + 1} samples" in err


@pytest.mark.realdata
def test_synth_streams_a_real_p300_recording(shared_data, source_id):
    from decoder.calibration import read_all

    files = sorted((shared_data / "eeg-notebooks-p300" / "subject1-session1").glob("*.csv"))[:2]
    raws = read_all(files)
    person = RecordedSubject(raws, "2", "1", np.random.default_rng(0), trajectory=None)
    assert person.ch_names == ["TP9", "AF7", "AF8", "TP10"]  # Right AUX is no EEG
    subject = SyntheticSubject(
        np.random.default_rng(0),
        name=f"rec-{source_id[-8:]}",
        source_id=source_id,
        open_loop=True,
        person=person,
    )
    with subject, StreamReceiver(source_id=source_id, bufsize=30.0) as eeg:
        assert eeg.wait_for_samples(int(6 * person.sfreq), 15.0)
        data, _ = eeg.get_data(30.0)
    assert subject.truth  # the scripted moves played real target / non-target epochs
    played = person.pool_summary()["calibration"]
    assert played["played_error"] + played["played_correct"] == len(subject.truth)
    # real scalp EEG in µV: tens of µV, not volts and not a flat line
    assert data.shape[0] == 4 and 1.0 < float(np.median(np.std(data, axis=1))) < 500.0
