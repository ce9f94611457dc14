"""Replay over real LSL: the bci-essentials XDF comes back sample for sample."""

from __future__ import annotations

import numpy as np
import pytest
import pyxdf

from app.errors import UserError
from app.recording.player import Replayer, read_streams
from app.recording.xdf_writer import XdfWriter, description_xml
from app.streams.clock import StreamClock
from app.streams.receivers import MarkerReceiver, StreamReceiver

BCI_XDF = "bci-essentials/sub-P001_ses-S001_task-P300Checkboard_run-001_eeg.xdf"


@pytest.mark.lsl
@pytest.mark.realdata
def test_replay_of_real_xdf_reproduces_samples_and_markers(shared_data, source_id):
    path = shared_data / BCI_XDF
    original = {s["info"]["name"][0]: s for s in pyxdf.load_xdf(str(path))[0]}
    streams = read_streams(path)
    assert {s.name for s in streams} == set(original)
    speed = 25.0
    clock = StreamClock(speed)
    player = Replayer(streams, clock=clock, prefix="rp", source_prefix=source_id).open()
    eeg_src = player.out_source_id(next(s for s in streams if s.type == "EEG"))
    with (
        StreamReceiver(source_id=eeg_src, bufsize=120.0, dejitter=False, clock=clock) as eeg,
        MarkerReceiver(name="rp-UnityMarkerStream", stype=None) as unity,
        MarkerReceiver(name="rp-PythonResponse", stype=None) as resp,
    ):
        assert player.wait_for_consumers(10.0)
        player.start()
        assert player.join(timeout=74.5 / speed + 20)
        n_eeg = len(original["g.USBamp-1"]["time_stamps"])
        assert eeg.wait_for_samples(n_eeg, timeout=10.0)
        assert unity.wait_for_markers(40, timeout=5.0) and resp.wait_for_markers(34, 5.0)
        data, ts = eeg.get_data()
        markers = unity.read_new()
        responses = resp.read_new()
        assert eeg.ch_names == ["F3", "Fz", "F4", "FC3", "FCz", "FC4", "C5", "C3", "C1", "Cz",
                                "C2", "C4", "C6", "CP5", "CP4", "Pz"]  # fmt: skip
        assert eeg.sfreq == 256.0 and eeg.info.type == "EEG"
        assert unity.info.type == "LSL_Marker_Strings"
    player.stop()
    src = original["g.USBamp-1"]
    np.testing.assert_array_equal(data.T, src["time_series"])
    # original relative timing, on the accelerated timeline
    np.testing.assert_allclose(ts - ts[0], src["time_stamps"] - src["time_stamps"][0], atol=2e-3)
    um = original["UnityMarkerStream"]
    assert [m for _, m in markers] == [v[0] for v in um["time_series"]]
    np.testing.assert_allclose(
        [t - ts[0] for t, _ in markers], um["time_stamps"] - src["time_stamps"][0], atol=2e-3
    )
    assert [m for _, m in responses] == [v[0] for v in original["PythonResponse"]["time_series"]]


@pytest.mark.realdata
def test_every_shared_file_replays_or_fails_clearly(shared_data):
    files = sorted(p for p in shared_data.rglob("*") if p.suffix in (".xdf", ".csv"))
    assert len(files) >= 10
    for path in files:
        skipped: list[str] = []
        streams = read_streams(path, skipped)
        assert streams, path
        for s in streams:
            assert s.n_samples > 0 and np.all(np.diff(s.timestamps) >= 0), (path, s.name)
            assert len(s.ch_names) == (1 if s.channel_format == "string" else s.data.shape[1])
        if path.name == "empty_streams.xdf":
            assert len(skipped) == 2
        if path.name == "clock_resets.xdf":
            eeg = next(s for s in streams if s.type == "EEG")
            assert eeg.n_samples == 27815 and eeg.sfreq == 100.0
        if path.suffix == ".csv":
            names = {s.type for s in streams}
            assert names == {"EEG", "Markers"}


def test_bad_files_fail_with_one_line(tmp_path):
    fake = tmp_path / "fake.xdf"
    fake.write_bytes(b"not an xdf file")
    with pytest.raises(UserError, match="not an XDF file"):
        read_streams(fake)
    with pytest.raises(UserError, match="not found"):
        read_streams(tmp_path / "missing.xdf")
    empty = tmp_path / "empty.xdf"
    w = XdfWriter(empty)
    w.add_stream(1, description_xml("nothing", "EEG", ["Cz"], 100.0, "float32"))
    w.close()
    with pytest.raises(UserError, match="no stream holds a sample"):
        read_streams(empty)
    garbage = tmp_path / "x.edf"
    garbage.write_text("this is no EDF")
    with pytest.raises(UserError, match=r"x\.edf"):
        read_streams(garbage)


@pytest.mark.lsl
@pytest.mark.realdata
def test_replay_command(shared_data, tmp_path, capsys):
    from app.cli import main

    assert main(["replay", str(shared_data / "xdf-examples/empty_streams.xdf"), "--speed", "50",
                 "--name", f"t{tmp_path.name[-6:]}"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert "skipping 'Empty data stream: test stream 0 counter'" in err
    assert "done: 11 samples pushed" in err
    bad = tmp_path / "bad.xdf"
    bad.write_bytes(b"XDF:garbage")
    assert main(["replay", str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines() == [
        "errp-irl replay: error: bad.xdf: no stream holds a sample: nothing to replay"
    ]
