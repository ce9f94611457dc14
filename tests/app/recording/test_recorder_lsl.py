"""The recorder: XDF that pyxdf and the decoder's reader open, even after kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pylsl
import pytest
import pyxdf
from waiting import wait_until

from app.errors import UserError
from app.recording.player import read_streams
from app.recording.recorder import Recorder
from app.synth.subject import SyntheticSubject
from decoder.readers import read_recording

pytestmark = pytest.mark.lsl


def _subject(source_id: str) -> SyntheticSubject:
    return SyntheticSubject(
        np.random.default_rng(5),
        name=f"rec-{source_id[-8:]}",
        source_id=source_id,
        open_loop=True,
        interval=(0.3, 0.4),
        n_channels=16,
        index_channel=True,
    )


def _streams(path) -> dict[str, dict]:
    streams, _ = pyxdf.load_xdf(str(path))
    return {s["info"]["name"][0]: s for s in streams}


def test_record_in_process_reads_back(tmp_path, source_id):
    out = tmp_path / "session.xdf"
    with _subject(source_id) as subject:
        names = [subject.name, subject.truth_name]
        with Recorder(out, names=names, flush_interval=0.2) as rec:
            assert rec.wait_for_streams(2, timeout=10.0)
            assert wait_until(lambda: len(subject.truth) >= 6, 10.0)
        n_recorded = {r.name: r.n_samples for r in rec.streams.values()}
    streams = _streams(out)
    eeg, truth = streams[subject.name], streams[subject.truth_name]
    idx = eeg["time_series"][:, -1]
    np.testing.assert_array_equal(idx, np.arange(idx[0], idx[0] + len(idx)))
    assert len(idx) == n_recorded[subject.name] > 512
    assert eeg["info"]["desc"][0]["channels"][0]["channel"][9]["label"] == ["FCz"]
    assert int(eeg["footer"]["info"]["sample_count"][0]) == len(idx)
    # markers: labels, move ids and timestamps as the subject published them
    published = {e.move_id: (e.timestamp, "error" if e.error else "correct") for e in subject.truth}
    got = list(zip(truth["time_stamps"], truth["time_series"], strict=True))
    assert len(got) >= 5
    for t, (label, move_id) in got:
        stamp, text = published[int(move_id)]
        assert abs(stamp - t) < 1e-3 and text == label
    # the decoder's reader (and so MNE) reads it with the truth markers as annotations
    raw = read_recording(out)
    assert raw.ch_names[:2] == ["Fp1", "Fp2"] and raw.info["sfreq"] == 512.0
    assert set(raw.annotations.description) <= {"error", "correct"}
    assert len(raw.annotations) >= 4
    # and errp-irl replay plays it back
    replayed = {s.name: s for s in read_streams(out)}
    assert set(replayed) == {subject.name, subject.truth_name}
    np.testing.assert_array_equal(replayed[subject.name].data[:, -1], idx)
    assert replayed[subject.name].ch_names[-1] == "sample_index"


@pytest.mark.slow  # a recorder process killed mid-stream, ~6 s
def test_kill_9_loses_at_most_the_last_second(tmp_path, source_id):
    out = tmp_path / "killed.xdf"
    with _subject(source_id) as subject:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "record", str(out), "--stream", subject.name,
             "--stream", subject.truth_name],
            stderr=subprocess.DEVNULL,
            env=env,
        )  # fmt: skip
        try:
            assert wait_until(lambda: out.exists() and out.stat().st_size > 200_000, 30.0)
            t_kill = pylsl.local_clock()
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == -signal.SIGKILL
    streams = _streams(out)  # no footer, killed mid-run: still readable
    eeg = streams[subject.name]
    assert "footer" not in eeg
    idx = eeg["time_series"][:, -1]
    np.testing.assert_array_equal(idx, np.arange(idx[0], idx[0] + len(idx)))
    assert eeg["time_stamps"][-1] > t_kill - 1.0
    raw = read_recording(out)
    assert raw.n_times == len(idx)
    assert np.isfinite(raw.get_data()).all()


def test_record_refuses_bad_arguments(tmp_path):
    with pytest.raises(UserError, match=r"\*\.xdf"):
        Recorder(tmp_path / "x.fif", names=["a"])
    with pytest.raises(UserError, match="does not exist"):
        Recorder(tmp_path / "nope" / "x.xdf", names=["a"])
    with pytest.raises(UserError, match="pattern"):
        Recorder(tmp_path / "x.xdf", pattern="(")


def test_ctrl_c_closes_the_file_cleanly(tmp_path, source_id):
    out = tmp_path / "interrupted.xdf"
    with _subject(source_id) as subject:
        proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "record", str(out), "--stream", subject.name],
            stderr=subprocess.DEVNULL,
        )
        try:
            assert wait_until(lambda: out.exists() and out.stat().st_size > 40_000, 30.0)
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=15) == 130  # app.signals: 128 + SIGINT, file complete
        finally:
            if proc.poll() is None:
                proc.kill()
    eeg = _streams(out)[subject.name]
    # a clean stop writes the footer LabRecorder writes
    assert int(eeg["footer"]["info"]["sample_count"][0]) == len(eeg["time_stamps"]) > 0


def test_recording_survives_a_lost_stream(tmp_path, source_id):
    out = tmp_path / "lost.xdf"
    first = _subject(source_id).start()
    with Recorder(out, names=[first.name], flush_interval=0.2) as rec:
        assert rec.wait_for_streams(1, timeout=10.0)
        assert wait_until(lambda: rec.streams[1].n_samples > 300, 10.0)
        first.stop()
        n_before = rec.streams[1].n_samples
        with _subject(source_id):  # same source id: liblsl reconnects the inlet
            assert wait_until(lambda: rec.streams[1].n_samples > n_before + 300, 15.0)
    eeg = _streams(out)[first.name]
    idx = eeg["time_series"][:, -1]
    # one discontinuity: the second subject counts from 0 again; the recorder reconnects
    # within ~1 s of its return (samples pushed before that are not sent by LSL)
    (restart,) = np.flatnonzero(np.diff(idx) != 1)
    assert restart + 1 >= 300 and len(idx) - restart - 1 >= 300
    assert idx[restart + 1] < 2 * 512
    assert rec.streams[1].n_losses == 2  # the second subject also ended before the recorder
    assert len(eeg["clock_times"]) >= 2  # an offset per connection at least
    assert np.all(np.diff(eeg["time_stamps"]) > 0)


def test_session_recorder_records_only_what_it_bound(tmp_path, source_id):
    """Another process's stream with the session's own names (a second session with the
    same prefix, a spoofer) is never recorded, and readers keep the header's streams."""
    from app.streams.info import marker_info
    from app.streams.outlet import Outlet
    from decoder.session_streams import listed_streams, own_streams

    name = f"bind-{source_id[-8:]}"
    own = Outlet(marker_info(f"{name}-labels", f"{source_id}-labels"))
    src = pylsl.StreamOutlet(pylsl.StreamInfo(f"{name}-eeg", "EEG", 2, 100.0, "float32", source_id))
    twins = [
        pylsl.StreamOutlet(pylsl.StreamInfo(f"{name}-labels", "Markers", 1, 0, "string", "x")),
        pylsl.StreamOutlet(pylsl.StreamInfo(f"{name}-eeg", "EEG", 2, 100.0, "float32", "y")),
    ]
    (eeg,) = pylsl.resolve_byprop("source_id", source_id, timeout=10)
    out = tmp_path / "s.xdf"
    rec = Recorder(out, streams=[eeg], session_id=f"{source_id}-session", flush_interval=0.1)
    own.tap(rec)
    with rec:
        assert rec.wait_for_streams(2, timeout=10.0)

        def eeg_recorded() -> bool:
            # The inlet hears only what is pushed after it connected: EEG flows into the file
            # before the first marker, so no marker falls before the EEG's start.
            src.push_chunk(np.ones((10, 2), np.float32))
            return any(r.n_samples > 0 for r in rec.streams.values() if r.name == f"{name}-eeg")

        assert wait_until(eeg_recorded, 10.0, poll=0.1)  # 10 samples per 0.1 s: 100 Hz
        for _ in range(10):
            own.push_sample(["error"], pylsl.local_clock())
            twins[0].push_sample(["error"])
            src.push_chunk(np.ones((10, 2), np.float32))
            twins[1].push_chunk(np.full((10, 2), 7, np.float32))
            time.sleep(0.1)  # 10 samples per 0.1 s: the declared 100 Hz
        for _ in range(10):
            # EEG goes on after the last marker, so no marker falls at the EEG's very end (the
            # reader drops markers beyond the EEG, and dejittered stamps may end a hair early),
            # while discovery (every 0.25 s) has had time to see the twins.
            src.push_chunk(np.ones((10, 2), np.float32))
            time.sleep(0.1)
    streams, header = pyxdf.load_xdf(str(out))
    assert sorted(s["info"]["source_id"][0] for s in streams) == sorted(
        [source_id, f"{source_id}-labels"]
    )
    assert len(listed_streams(header)) == 2 and len(own_streams(streams, header)) == 2
    (labels,) = [s for s in streams if s["info"]["type"][0] == "Markers"]
    assert len(labels["time_stamps"]) == 10
    recording = read_recording(out)  # the decoder's reader: the session's own markers only
    assert list(recording.annotations.description).count("error") == 10
