"""Epoching: alignment to marker times, picks, decimation, baseline, rejection counts."""

from __future__ import annotations

import functools

import mne
import numpy as np
import pytest

from decoder.dataset import extract_epochs
from decoder.epochs import Epocher, EpochSettings, default_picks
from decoder.errors import DecoderInputError
from decoder.preprocessing import FilterSettings

SFREQ = 512.0
NO_FILTER = FilterSettings(l_freq=None, h_freq=None, car=False)
# the synthetic recordings here are zeros with spikes: no flat-channel check
NoFlat = functools.partial(EpochSettings, flat_uv=None)


def _raw(names, onsets, labels, n=512 * 20, rng=None):
    data = np.zeros((len(names), n)) if rng is None else rng.normal(0, 1e-6, (len(names), n))
    raw = mne.io.RawArray(data, mne.create_info(names, SFREQ, "eeg"), verbose=False)
    raw.set_annotations(mne.Annotations(onsets, np.zeros(len(onsets)), labels))
    return raw


@pytest.mark.parametrize("tmin", [0.0, -0.25])
def test_spike_at_known_lag_lands_on_its_sample(tmin):
    lag = 0.3125  # 160 samples at 512 Hz: a multiple of the decimation factor 8
    onsets = [2.0, 5.5, 9.25]
    raw = _raw(["Fz", "Cz", "Pz"], onsets, ["error", "correct", "error"])
    data = raw.get_data()
    for t in onsets:
        data[1, round((t + lag) * SFREQ)] = 40e-6
    raw._data = data
    es = extract_epochs([raw], NO_FILTER, NoFlat(tmin=tmin, tmax=0.8), "error", "correct")
    assert es.picks == ["Fz", "Cz"]  # fronto-central defaults present; Pz is not one
    assert es.X.shape == (3, 2, len(es.times))
    peak = np.argmax(es.X[:, 1], axis=1)
    np.testing.assert_allclose(es.times[peak], lag)
    assert es.times[1] - es.times[0] == pytest.approx(8 / SFREQ)  # decimated to 64 Hz
    assert es.X[:, 1].max() == pytest.approx(40.0)  # microvolts


def test_filtered_spike_keeps_causal_alignment():
    """Through the causal band-pass, nothing of the spike appears before its sample."""
    raw = _raw(["Fz", "FCz", "Cz", "C1"], [6.0], ["error"])  # after the 5 s warm-up
    raw._data[2, int(6.5 * SFREQ)] = 100e-6
    raw.set_annotations(raw.annotations + mne.Annotations([12.0], [0], ["correct"]))
    es = extract_epochs([raw], FilterSettings(), NoFlat(reject_uv=None), "error", "correct")
    x = es.X[0, es.picks.index("Cz")]
    before = es.times < 0.5
    assert np.abs(x[before]).max() < 1e-6
    assert np.abs(x[~before]).max() > 1.0


def test_default_picks_fall_back_to_all_eeg():
    assert default_picks(["TP9", "AF7", "AF8", "TP10", "AUX"], np.array([1, 1, 1, 1, 0], bool)) == [
        "TP9", "AF7", "AF8", "TP10",
    ]  # fmt: skip
    assert default_picks(["fcz", "O1", "CZ"], np.ones(3, bool)) == ["fcz", "CZ"]


def test_rejection_is_counted_per_class(rng):
    onsets = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 19.9]
    labels = ["error", "correct", "error", "correct", "correct", "error", "correct"]
    raw = _raw(["Fz", "Cz"], onsets, labels, rng=rng)
    raw._data[0, int(3.4 * SFREQ)] += 500e-6  # artefact in the 2nd error epoch
    raw._data[1, int(4.1 * SFREQ)] += 500e-6  # and in the 2nd correct epoch
    es = extract_epochs([raw], NO_FILTER, EpochSettings(reject_uv=100.0), "error", "correct")
    zero = {"gap": 0, "non_finite": 0, "warm_up": 0, "flat_channel": 0}
    assert es.counts["error"] == {"markers": 3, "used": 2, "rejected": 1, "outside": 0, **zero}
    # the last marker's window runs past the end of the recording
    assert es.counts["correct"] == {"markers": 4, "used": 2, "rejected": 1, "outside": 1, **zero}
    assert list(es.y) == [1, 0, 0, 1]  # time order


def test_baseline_and_bad_settings():
    raw = _raw(["Fz", "Cz"], [2.0, 4.0], ["error", "correct"])
    raw._data += 30e-6
    es = extract_epochs(
        [raw], NO_FILTER, NoFlat(tmin=-0.2, baseline=(-0.2, 0.0)), "error", "correct"
    )
    np.testing.assert_allclose(es.X, 0.0, atol=1e-9)
    with pytest.raises(DecoderInputError, match="baseline"):
        Epocher(EpochSettings(baseline=(-0.5, 0.0)), ["Fz"], SFREQ, np.ones(1, bool))
    with pytest.raises(DecoderInputError, match="tmax must exceed"):
        Epocher(EpochSettings(tmin=0.5, tmax=0.1), ["Fz"], SFREQ, np.ones(1, bool))
    with pytest.raises(DecoderInputError, match="not in the recording"):
        Epocher(EpochSettings(picks=("Oz",)), ["Fz"], SFREQ, np.ones(1, bool))
    with pytest.raises(DecoderInputError, match=r"no error marker 'S 1'.*'error', 'correct'"):
        extract_epochs([raw], NO_FILTER, NoFlat(), "S 1", "correct")


def test_markers_match_as_text_or_number():
    from decoder.dataset import marker_matches

    assert marker_matches("2", "2.0") and marker_matches("error", "error")
    assert not marker_matches("2", "1") and not marker_matches("error", "Error")
    raw = _raw(["Fz", "Cz"], [2.0, 4.0, 6.0], ["2", "1", "2.0"])
    es = extract_epochs([raw], NO_FILTER, NoFlat(), "2", "1")
    assert es.counts["error"]["markers"] == 2
    with pytest.raises(DecoderInputError, match="must differ"):
        extract_epochs([raw], NO_FILTER, NoFlat(), "2", "2.0")
