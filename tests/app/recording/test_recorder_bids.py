"""export-bids: a session recording becomes a BIDS dataset that mne-bids reads back."""

from __future__ import annotations

import numpy as np
import pytest
from mne_bids import BIDSPath, read_raw_bids

from app.cli import main
from app.errors import UserError
from app.recording.xdf_writer import XdfWriter, description_xml
from app.synth.signal import simulate_calibration_raw


def _session_xdf(path, rng) -> tuple[np.ndarray, list[tuple[float, str]]]:
    raw = simulate_calibration_raw(12.0, rng, n_channels=16, sfreq=256.0)
    data = raw.get_data().T * 1e6
    ts = 1000.0 + np.arange(len(data)) / 256.0
    marks = [(1000.0 + a["onset"], a["description"]) for a in raw.annotations]
    w = XdfWriter(path)
    w.add_stream(1, description_xml("errp-irl-synth", "EEG", raw.ch_names, 256.0, "float32"))
    w.add_stream(2, description_xml("errp-irl-synth-truth", "Markers", ["m"], 0.0, "string"))
    w.write_numeric(1, data.astype(np.float32), ts, "float32")
    w.write_strings(2, [[d] for _, d in marks], [t for t, _ in marks])
    w.close()
    return data, marks


def test_export_bids_round_trip(tmp_path, rng, capsys):
    xdf = tmp_path / "session.xdf"
    data, marks = _session_xdf(xdf, rng)
    root = tmp_path / "bids"
    argv = ["export-bids", str(xdf), "--bids-root", str(root), "--subject", "01"]
    assert main([*argv, "--session", "a", "--run", "1"]) == 0
    assert "sub-01_ses-a_task-errp_run-1_eeg.edf" in capsys.readouterr().out
    bp = BIDSPath(subject="01", session="a", task="errp", run=1, root=root, datatype="eeg")
    raw = read_raw_bids(bp, verbose="error")
    assert raw.ch_names == ["Fp1", "Fp2", *raw.ch_names[2:]] and len(raw.ch_names) == 16
    assert raw.info["sfreq"] == 256.0 and raw.info["line_freq"] == 50.0
    # EDF stores 16-bit samples: equal to well under a microvolt
    np.testing.assert_allclose(raw.get_data().T * 1e6, data, atol=0.5)
    assert set(raw.annotations.description) <= {"error", "correct"}
    assert len(raw.annotations) == len(marks)
    np.testing.assert_allclose(raw.annotations.onset, [t - 1000.0 for t, _ in marks], atol=1e-2)
    # a second export of the same entities needs --overwrite
    assert main([*argv, "--session", "a", "--run", "1"]) == 2
    assert "--overwrite" in capsys.readouterr().err


def test_export_bids_refuses_bad_labels(tmp_path, rng):
    from app.recording.bids_export import export_bids

    xdf = tmp_path / "session.xdf"
    _session_xdf(xdf, rng)
    with pytest.raises(UserError, match="letters and digits"):
        export_bids(xdf, tmp_path / "bids", "sub-01")
    with pytest.raises(UserError, match="not found"):
        export_bids(tmp_path / "missing.xdf", tmp_path / "bids", "01")


def _online_xdf(path, rng, seconds: float = 12.3):
    """A session-like file: EEG, move markers, labels, agent events and the ErrP stream."""
    from app.streams.markers import MoveMarker, format_move

    sfreq = 256.0
    raw = simulate_calibration_raw(seconds, rng, n_channels=16, sfreq=sfreq)
    data = raw.get_data().T * 1e6
    t0 = 500.0
    ts = t0 + np.arange(len(data)) / sfreq
    move_t = t0 + 1.0 + 1.5 * np.arange(6)
    moves = [format_move(MoveMarker(10 + k, k, 2, 0, k)) for k in range(6)]
    labels = ["scripted-error" if k == 2 else "scripted-correct" for k in range(6)]
    w = XdfWriter(path)
    w.add_stream(1, description_xml("amp", "EEG", raw.ch_names, sfreq, "float32"))
    w.add_stream(2, description_xml("errp-irl-moves", "Markers", ["m"], 0.0, "string"))
    w.add_stream(3, description_xml("errp-irl-labels", "Markers", ["m"], 0.0, "string"))
    w.add_stream(4, description_xml("errp-irl-agent", "Markers", ["m"], 0.0, "string"))
    w.add_stream(5, description_xml("errp-irl-errp", "ErrP", ["move_id", "p_error"], 0.0,
                                    "double64"))  # fmt: skip
    w.write_numeric(1, data.astype(np.float32), ts, "float32")
    w.write_strings(2, [[m] for m in moves], list(move_t))
    w.write_strings(3, [[lab] for lab in labels], list(move_t))
    w.write_strings(4, [['{"event":"iteration","t":0.5}']], [t0 + 9.0])
    p = np.array([[10 + k, 0.1 * k] for k in range(6)])
    w.write_numeric(5, p, move_t + 0.9, "double64")
    w.close()
    return moves


def test_export_bids_normalises_events_and_keeps_the_date(tmp_path, rng, caplog):
    import csv
    import json
    import logging

    from app.recording.bids_export import export_bids, xdf_datetime

    xdf = tmp_path / "online.xdf"
    _online_xdf(xdf, rng)
    root = tmp_path / "bids"
    with caplog.at_level(logging.INFO, logger="app.recording.bids_export"):
        bp = export_bids(
            xdf, root, "02", dataset_name="ErrP pilot", authors=("A. Researcher", "B. Engineer")
        )
    assert "the last 0.3" in caplog.text  # said, not padded
    events = bp.copy().update(suffix="events", extension=".tsv").fpath
    with events.open() as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    assert {r["trial_type"] for r in rows} == {"move", "error", "correct", "iteration"}
    moves = [r for r in rows if r["trial_type"] == "move"]
    assert [int(r["move_id"]) for r in moves] == list(range(10, 16))
    assert [float(r["p_error"]) for r in moves] == pytest.approx([0.1 * k for k in range(6)])
    error = [r for r in rows if r["trial_type"] == "error"]
    assert [r["move_id"] for r in error] == ["12"]  # the label knows its move
    sidecar = json.loads(events.with_suffix(".json").read_text())
    assert "move_id" in sidecar and "p_error" in sidecar
    raw = read_raw_bids(bp, verbose="error")
    assert raw.info["meas_date"] == xdf_datetime(xdf)
    assert raw.n_times == 12 * 256  # whole 1-s records, nothing appended
    desc = json.loads((root / "dataset_description.json").read_text())
    assert desc["Name"] == "ErrP pilot" and desc["Authors"] == ["A. Researcher", "B. Engineer"]
    # A second subject joins the same dataset and the participants table.
    export_bids(xdf, root, "03")
    assert "sub-02" in (root / "participants.tsv").read_text()
    assert "sub-03" in (root / "participants.tsv").read_text()


def test_failed_export_leaves_no_half_written_tree(tmp_path, rng, monkeypatch):
    import app.recording.bids_export as bids_export

    xdf = tmp_path / "online.xdf"
    _online_xdf(xdf, rng)

    def fail(*args, **kwargs):
        raise UserError("disk full")  # after mne-bids wrote its files into the staging tree

    monkeypatch.setattr(bids_export, "_add_columns", fail)
    with pytest.raises(UserError, match="disk full"):
        bids_export.export_bids(xdf, tmp_path / "bids", "02")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["online.xdf"]
