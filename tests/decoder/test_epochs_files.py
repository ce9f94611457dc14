"""Epochs files (MNE ``-epo.fif``, epoched EEGLAB ``.set``) in calibrate and evaluate."""

from __future__ import annotations

import mne
import numpy as np
import pytest

from decoder.calibration import calibrate_files, evaluate, read_all
from decoder.epochs import EpochSettings
from decoder.errors import DecoderInputError
from decoder.readers import epochs_span, read_recording


def _epochs(rng, seconds=200.0, tmin=-0.1, tmax=0.6):
    from app.synth.signal import simulate_calibration_raw

    raw = simulate_calibration_raw(seconds, rng, n_channels=16, sfreq=256.0)
    events, ids = mne.events_from_annotations(
        raw, event_id={"error": 1, "correct": 2}, verbose="error"
    )
    return mne.Epochs(
        raw, events, ids, tmin=tmin, tmax=tmax, baseline=None, preload=True, verbose="error"
    )


@pytest.fixture(scope="module")
def epo_files(tmp_path_factory):
    rng = np.random.default_rng(5)
    folder = tmp_path_factory.mktemp("epochs")
    paths = []
    for k in range(2):
        path = folder / f"S02_Sess0{k + 1}-epo.fif"
        _epochs(rng).save(path, verbose="error")
        paths.append(path)
    return paths


def test_epochs_become_markers_at_time_zero(epo_files):
    epochs = mne.read_epochs(epo_files[0], verbose="error")
    raw = read_recording(epo_files[0])
    assert epochs_span(raw) == pytest.approx((epochs.times[0], epochs.times[-1]))
    desc = list(raw.annotations.description)
    assert desc.count("error") == int((epochs.events[:, 2] == 1).sum())
    assert desc.count("correct") == int((epochs.events[:, 2] == 2).sum())
    assert desc.count("BAD_gap") == len(epochs) - 1
    # the first epoch's samples at its marker
    first = "error" if epochs.events[0, 2] == 1 else "correct"
    onset = raw.annotations.onset[desc.index(first)]
    k = round(onset * raw.info["sfreq"])
    zero = int(np.argmin(np.abs(epochs.times)))
    got = raw.get_data()[:, k - zero : k - zero + len(epochs.times)]
    np.testing.assert_allclose(got, epochs.get_data()[0])


def test_calibrate_and_evaluate_epochs_fif(epo_files):
    settings = EpochSettings(tmax=0.6)
    model, report = calibrate_files(
        epo_files[:1], "error", "correct", epoch_settings=settings, n_permutations=100
    )
    assert report["epochs"]["error"]["used"] == report["epochs"]["error"]["markers"] > 10
    assert report["auc"] > 0.7
    result = evaluate(model, read_all(epo_files[1:]))
    assert result["auc"] > 0.7


def test_window_past_the_epochs_names_the_flag(epo_files):
    with pytest.raises(DecoderInputError, match=r"runs past the epochs .* pass --tmax 0\.6$"):
        calibrate_files(epo_files[:1], "error", "correct", n_permutations=0)
    with pytest.raises(DecoderInputError, match=r"pass --tmin -0\.1$"):
        calibrate_files(
            epo_files[:1], "error", "correct", n_permutations=0,
            epoch_settings=EpochSettings(tmin=-0.3, tmax=0.5),
        )  # fmt: skip


def test_epoched_eeglab_set(tmp_path, rng):
    pytest.importorskip("eeglabio")
    epochs = _epochs(rng, seconds=120.0)
    path = tmp_path / "s1.set"
    mne.export.export_epochs(path, epochs, fmt="eeglab", verbose="error")
    raw = read_recording(path)
    assert epochs_span(raw) == pytest.approx((epochs.times[0], epochs.times[-1]), abs=1e-3)
    assert list(raw.annotations.description).count("error") == len(epochs["error"])
