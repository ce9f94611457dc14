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
    assert list(raw.annotations.description) == [d for _, d in marks]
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
