"""Causal chain: chunking invariance, MNE's frequency response, average reference."""

from __future__ import annotations

import itertools

import mne
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from decoder.errors import DecoderInputError
from decoder.preprocessing import CausalFilter, FilterSettings, design_sos

SFREQ = 256.0
MASK = np.array([True, True, True, True, False])  # four EEG channels and one aux


def _signal(n=2000):
    rng = np.random.default_rng(42)
    x = rng.normal(0, 10, size=(5, n)).cumsum(axis=1) * 0.1 + rng.normal(0, 5, size=(5, n))
    return x + np.array([[-6000.0], [300.0], [0.0], [25.0], [1000.0]])  # amplifier DC offsets


_X = _signal()


@settings(max_examples=40, deadline=None)
@given(
    cuts=st.lists(st.integers(min_value=1, max_value=_X.shape[1] - 1), max_size=25, unique=True),
    notch=st.sampled_from([None, 50.0]),
)
def test_output_does_not_depend_on_chunking(cuts, notch):
    fs = FilterSettings(notch=notch)
    whole = CausalFilter(fs, SFREQ, MASK).process(_X)
    chunked_filter = CausalFilter(fs, SFREQ, MASK)
    edges = [0, *sorted(cuts), _X.shape[1]]
    parts = [chunked_filter.process(_X[:, a:b]) for a, b in itertools.pairwise(edges)]
    # Small chunks are one matrix product, large ones scipy's recursion: the same linear map,
    # rounded differently; 1e-7 µV on inputs with offsets of 6000 µV (relative 2e-11).
    np.testing.assert_allclose(np.concatenate(parts, axis=1), whole, rtol=1e-10, atol=1e-7)


@pytest.mark.parametrize("freq", [0.02, 0.3, 2.0, 5.0, 12.0, 20.0, 30.0, 45.0])
def test_sinusoid_gain_matches_mne_design(freq):
    """Steady-state gain of the chain equals the magnitude response of MNE's IIR design."""
    fs = FilterSettings(car=False)
    design = mne.filter.create_filter(
        None, SFREQ, 0.1, 25.0, method="iir",
        iir_params=dict(order=4, ftype="butter", output="sos"), phase="forward", verbose=False,
    )  # fmt: skip
    _, h = signal.sosfreqz(design["sos"], worN=[freq], fs=SFREQ)
    n_periods = 40 if freq >= 1 else 4
    n = int(SFREQ * max(n_periods / freq, 60.0))
    t = np.arange(n) / SFREQ
    x = np.sin(2 * np.pi * freq * t)[None, :].repeat(5, axis=0)
    y = CausalFilter(fs, SFREQ, MASK).process(x)[0]
    tail = y[-int(SFREQ * min(n / SFREQ / 2, 4 / freq)) :] if freq >= 1 else y[n // 2 :]
    gain = np.sqrt(2) * tail.std()
    assert gain == pytest.approx(abs(h[0]), abs=0.02, rel=0.03)
    if 2.0 <= freq <= 12.0:
        assert gain > 0.95  # pass band
    if freq >= 45.0 or freq <= 0.02:
        assert gain < 0.1  # stop bands


def test_notch_removes_line_noise():
    t = np.arange(int(SFREQ * 20)) / SFREQ
    x = (np.sin(2 * np.pi * 50 * t) + np.sin(2 * np.pi * 10 * t))[None].repeat(5, axis=0)
    y = CausalFilter(FilterSettings(h_freq=None, notch=50.0, car=False), SFREQ, MASK).process(x)
    spec = np.abs(np.fft.rfft(y[0, -int(SFREQ * 10) :]))
    f = np.fft.rfftfreq(int(SFREQ * 10), 1 / SFREQ)
    assert spec[np.argmin(abs(f - 50))] < 0.05 * spec[np.argmin(abs(f - 10))]


def test_common_average_over_eeg_only():
    y = CausalFilter(FilterSettings(), SFREQ, MASK).process(_X)
    np.testing.assert_allclose(y[MASK].sum(axis=0), 0.0, atol=1e-8)
    aux_alone = CausalFilter(FilterSettings(car=False), SFREQ, MASK).process(_X)[4]
    np.testing.assert_allclose(y[4], aux_alone)  # the aux channel is filtered, not referenced
    assert np.abs(y[0]).max() < 200  # the -6000 µV offset left no transient


def test_bad_settings_and_chunks():
    with pytest.raises(DecoderInputError, match="Nyquist"):
        design_sos(FilterSettings(h_freq=200.0), SFREQ)
    with pytest.raises(DecoderInputError, match="below --h-freq"):
        design_sos(FilterSettings(l_freq=30.0, h_freq=20.0), SFREQ)
    with pytest.raises(DecoderInputError, match="shape"):
        CausalFilter(FilterSettings(), SFREQ, MASK).process(np.zeros((3, 10)))
    assert design_sos(FilterSettings(l_freq=None, h_freq=None), SFREQ).shape == (0, 6)
