"""EOG control: the synthetic subject's eyes follow the agent; a decoder of the eyes is caught."""

from __future__ import annotations

import mne
import numpy as np
import pytest

from app.synth.signal import EEGGenerator, simulate_calibration_raw
from decoder.calibration import calibrate
from decoder.epochs import EpochSettings

SFREQ = 256.0


@pytest.fixture(scope="module")
def saccade_raw():
    return simulate_calibration_raw(300.0, np.random.default_rng(71), n_channels=16,
                                    sfreq=SFREQ, eog=True, saccade_amplitude=40.0)  # fmt: skip


def test_saccades_are_move_locked_and_larger_after_errors(saccade_raw):
    from decoder.dataset import marker_samples

    heog = saccade_raw.get_data(picks=["HEOG"])[0] * 1e6
    amp = {}
    for label in ("error", "correct"):
        s = marker_samples(saccade_raw, label)
        win = np.stack([heog[k + int(0.2 * SFREQ) : k + int(0.6 * SFREQ)] for k in s])
        amp[label] = np.abs(win).max(axis=1).mean()
    assert amp["correct"] > 20 and amp["error"] > 1.6 * amp["correct"]
    assert saccade_raw.get_channel_types()[-1] == "eog"


def test_eye_movements_off_by_default_leave_the_signal_unchanged():
    a = EEGGenerator(np.random.default_rng(5), n_channels=16, sfreq=SFREQ)
    b = EEGGenerator(np.random.default_rng(5), n_channels=16, sfreq=SFREQ, eog=True)
    for g in (a, b):
        g.add_event(0.5, True)
    xa, xb = a.generate(512), b.generate(512)
    assert xb.shape[0] == xa.shape[0] + 1
    np.testing.assert_array_equal(xa, xb[:-1])  # no saccades unless saccade_amplitude > 0


def test_a_decoder_of_the_eog_channel_is_flagged(saccade_raw):
    _, eeg = calibrate([saccade_raw], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    assert eeg["eog_control"]["channels"] == ["HEOG"]
    assert abs(eeg["eog_control"]["spearman_r"]) < 0.3 and "eog_warning" not in eeg
    # the EOG signal fed in as an EEG channel (a driver that types everything EEG)
    raw = saccade_raw.copy()
    sneaky = mne.io.RawArray(raw.get_data(picks=["HEOG"]), mne.create_info(["X1"], SFREQ, "eeg"),
                             verbose=False)  # fmt: skip
    raw.add_channels([sneaky], force_update_info=True)
    _, eyes = calibrate([raw], "error", "correct", classifier="xdawn2_ts", n_permutations=0,
                        reference="none", epoch_settings=EpochSettings(picks=("X1",)))  # fmt: skip
    assert eyes["auc"] > 0.9  # it "works" ...
    assert eyes["eog_control"]["spearman_r"] > 0.8  # ... by reading the eyes, and is caught
    assert "follows the eye movements" in eyes["eog_warning"]
