"""Recording readers: markers become annotations, bad files end in one clear line."""

from __future__ import annotations

import mne
import numpy as np
import pytest
from decoder_testing import info_xml

from decoder.errors import DecoderInputError
from decoder.readers import read_recording


def _write_muse_csv(path, rng, marker_col="Marker", n=2560, sfreq=256.0):
    t = 1486223115.0 + np.arange(n) / sfreq
    eeg = rng.normal(0, 10, size=(n, 5))
    markers = np.zeros(n)
    markers[[100, 700, 1500]] = [1, 2, 1]
    rows = np.column_stack([t, eeg, markers])
    header = f"timestamps,TP9,AF7,AF8,TP10,Right AUX,{marker_col}"
    np.savetxt(path, rows, delimiter=",", header=header, comments="", fmt="%.6f")
    return eeg


@pytest.mark.parametrize("marker_col", ["Marker", "Marker0"])
def test_muse_csv_markers_and_types(tmp_path, rng, marker_col):
    path = tmp_path / "rec.csv"
    eeg = _write_muse_csv(path, rng, marker_col)
    raw = read_recording(path)
    assert raw.info["sfreq"] == 256.0
    assert raw.get_channel_types() == ["eeg"] * 4 + ["misc"]
    np.testing.assert_allclose(raw.get_data()[0] * 1e6, eeg[:, 0], atol=1e-5)
    assert list(raw.annotations.description) == ["1", "2", "1"]
    np.testing.assert_allclose(raw.annotations.onset, np.array([100, 700, 1500]) / 256.0)


def test_fif_and_edf_round_trip(tmp_path, rng):
    info = mne.create_info(["Fz", "Cz", "Pz"], 256.0, "eeg")
    raw = mne.io.RawArray(rng.normal(0, 1e-5, size=(3, 2560)), info, verbose=False)
    raw.set_annotations(mne.Annotations([1.0, 2.5], [0, 0], ["error", "correct"]))
    fif = tmp_path / "r_raw.fif"
    raw.save(fif, verbose=False)
    back = read_recording(fif)
    assert list(back.annotations.description) == ["error", "correct"]
    edf = tmp_path / "r.edf"
    mne.export.export_raw(edf, raw, verbose=False)
    back = read_recording(edf)
    assert back.ch_names == ["Fz", "Cz", "Pz"]
    assert list(back.annotations.description) == ["error", "correct"]
    np.testing.assert_allclose(back.annotations.onset, [1.0, 2.5], atol=1 / 256)


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("notes.txt", "hello", "unknown recording type"),
        ("bad.csv", "a,b,c\n1,2,3\n", "first column must be 'timestamps'"),
        ("nomark.csv", "timestamps,TP9\n1,2\n2,3\n", "no 'Marker' column"),
        ("text.csv", "timestamps,TP9,Marker\n1,x,0\n2,3,0\n", "unreadable CSV"),
        ("bad.edf", "not an edf at all", "cannot read bad.edf"),
        ("bad.xdf", "XDF? no", "cannot read bad.xdf as XDF"),
    ],
)
def test_bad_files_raise_one_line(tmp_path, name, content, match):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(DecoderInputError, match=match) as info:
        read_recording(path)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(DecoderInputError, match="not found"):
        read_recording(tmp_path / "nope.xdf")


@pytest.mark.realdata
def test_real_csv_and_xdf(shared_data):
    raw = read_recording(
        shared_data / "eeg-notebooks-p300/subject1-session1/data_2017-02-04-15_45_13.csv"
    )
    desc = list(raw.annotations.description)
    assert desc.count("2") == 32 and desc.count("1") == 165
    xdf = shared_data / "bci-essentials/sub-P001_ses-S001_task-P300Checkboard_run-001_eeg.xdf"
    raw = read_recording(xdf)
    assert raw.ch_names[:3] == ["F3", "Fz", "F4"] and raw.info["sfreq"] == 256.0
    assert sum(d.startswith("p300") for d in raw.annotations.description) >= 30
    with pytest.raises(DecoderInputError, match="no regular-rate stream named 'nope'"):
        read_recording(xdf, eeg_stream="nope")
    with pytest.raises(DecoderInputError, match="no stream of type EEG"):
        read_recording(shared_data / "xdf-examples/empty_streams.xdf")


def test_xdf_markers_use_clock_offsets_and_stream_choice(tmp_path, rng):
    from app.recording.xdf_writer import XdfWriter

    sfreq, n, t0 = 256.0, 256 * 20, 5000.0
    labels = ["Fz", "FCz", "Cz", "Pz"]
    eeg = rng.normal(0, 10, (n, 4)).astype(np.float32)
    ts = t0 + np.arange(n) / sfreq
    true_marker_times = t0 + np.array([2.0, 7.5, 13.25])
    offset = 0.5  # the marker source's clock runs 0.5 s behind the recorder's
    path = tmp_path / "rec.xdf"
    w = XdfWriter(path)
    w.add_stream(1, info_xml("cap", "EEG", 4, sfreq, "float32", labels))
    w.add_stream(2, info_xml("moves", "Markers", 1, 0, "string"))
    w.add_stream(3, info_xml("cap2", "EEG", 4, sfreq, "float32", labels))
    w.write_numeric(1, eeg, ts, "float32")
    w.write_numeric(3, eeg, ts, "float32")
    w.write_strings(2, [["error"], ["correct"], ["error"]], list(true_marker_times - offset))
    for k in range(5):
        w.write_clock_offset(1, t0 + 4 * k, 0.0)
        w.write_clock_offset(3, t0 + 4 * k, 0.0)
        w.write_clock_offset(2, t0 - offset + 4 * k, offset)
    w.write_footer(1, ts[0], ts[-1], n)
    w.write_footer(2, true_marker_times[0] - offset, true_marker_times[-1] - offset, 3)
    w.write_footer(3, ts[0], ts[-1], n)
    w.close()
    with pytest.raises(DecoderInputError, match=r"several EEG streams.*--eeg-stream"):
        read_recording(path)
    raw = read_recording(path, eeg_stream="cap")
    assert raw.ch_names == labels and raw.info["sfreq"] == sfreq
    np.testing.assert_allclose(raw.get_data()[2] * 1e6, eeg[:, 2], rtol=1e-6)
    assert list(raw.annotations.description) == ["error", "correct", "error"]
    np.testing.assert_allclose(raw.annotations.onset, true_marker_times - t0, atol=0.5 / sfreq)
