"""Channel and filter sense: trigger names, EOG plausibility, the automatic notch, refusals."""

from __future__ import annotations

import mne
import numpy as np
import pytest

from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate
from decoder.channels import type_from_name
from decoder.errors import DecoderInputError
from decoder.quality import assess_channels

SFREQ = 256.0


@pytest.mark.parametrize(
    "name", ["FeedBackEvent", "TriggerIn", "DIN_marker", "Status", "StimChannel", "TRG", "STI 014"]
)
def test_trigger_words_anywhere_in_the_name_are_not_eeg(name):
    assert type_from_name(name) == "stim"


@pytest.mark.parametrize("name", ["Cz", "FCz", "TP9", "Fp1", "FT10", "Iz", "AFz", "POz"])
def test_electrode_names_stay_eeg(name):
    assert type_from_name(name) is None


@pytest.fixture(scope="module")
def raw_with_fake_eog():
    """16 EEG channels, a 0/1 trigger column typed EOG, markers error/correct."""
    raw = simulate_calibration_raw(150.0, np.random.default_rng(3), n_channels=16, sfreq=SFREQ)
    trig = np.zeros((1, raw.n_times))
    for onset in raw.annotations.onset:
        k = int(onset * SFREQ)
        trig[0, k : k + 10] = 1.0
    info = mne.create_info(["Feedback"], SFREQ, ["eog"])
    raw.add_channels([mne.io.RawArray(trig, info, verbose="error")], force_update_info=True)
    return raw


def test_a_trigger_typed_eog_is_not_used_as_eog(raw_with_fake_eog):
    _, report = calibrate([raw_with_fake_eog], "error", "correct", classifier="xdawn2_ts",
                          n_permutations=0)  # fmt: skip
    assert "Feedback" in report["eog_skipped"]
    assert "distinct values" in report["eog_skipped"]["Feedback"]
    assert "eog_control" not in report and "eog_warning" not in report


def test_notch_auto_none_without_a_line_peak(rng):
    x = rng.normal(0, 10, size=(8, int(60 * SFREQ)))  # white: no mains peak
    q = assess_channels(x, SFREQ, [f"E{i}" for i in range(8)])
    assert q.line_freq is None
    t = np.arange(x.shape[1]) / SFREQ
    q50 = assess_channels(x + 20 * np.sin(2 * np.pi * 50 * t), SFREQ, [f"E{i}" for i in range(8)])
    assert q50.line_freq == 50.0


def test_notch_auto_none_on_data_low_passed_below_the_mains():
    raw = simulate_calibration_raw(150.0, np.random.default_rng(4), n_channels=16, sfreq=SFREQ)
    model, _ = calibrate([raw], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    assert model.filter.notch == 50.0  # the synthetic subject has mains at 50 Hz
    low = raw.copy().filter(None, 25.0, verbose="error")
    assert low.info["lowpass"] == 25.0
    model, _ = calibrate([low], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    assert model.filter.notch is None


def _keep_markers(raw, label, n):
    ann = raw.annotations
    keep = np.flatnonzero(ann.description == label)[:n]
    drop = np.setdiff1d(np.flatnonzero(ann.description == label), keep)
    out = raw.copy()
    out.annotations.delete(drop)
    return out


def test_refusal_names_too_few_markers():
    raw = simulate_calibration_raw(150.0, np.random.default_rng(6), n_channels=16, sfreq=SFREQ)
    few = _keep_markers(raw, "error", 4)
    with pytest.raises(DecoderInputError, match=r"only 4 error markers \('error'\)") as err:
        calibrate([few], "error", "correct", n_permutations=0)
    assert "--reject" not in str(err.value) and "record more" in str(err.value)


def test_refusal_names_rejection_when_markers_were_enough():
    from decoder.epochs import EpochSettings

    raw = simulate_calibration_raw(150.0, np.random.default_rng(6), n_channels=16, sfreq=SFREQ)
    with pytest.raises(DecoderInputError, match=r"error epochs usable \(.*rejected: amplitude"
                       r".*relax --reject") as err:  # fmt: skip
        calibrate([raw], "error", "correct", n_permutations=0,
                  epoch_settings=EpochSettings(reject_uv=5.0))  # fmt: skip
    assert "markers (" not in str(err.value)
