"""The online decoder, driven step by step offline, equals the calibration chain."""

from __future__ import annotations

import numpy as np
import pytest

from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate
from decoder.dataset import extract_epochs, marker_samples
from decoder.errors import DecoderInputError
from decoder.online import Decision, OnlineDecoder
from decoder.preprocessing import WARMUP_SECONDS


@pytest.fixture(scope="module")
def calibrated():
    rng = np.random.default_rng(7)
    raw = simulate_calibration_raw(150.0, rng, n_channels=16, sfreq=256.0)
    model, _ = calibrate([raw], "error", "correct", classifier="xdawn4_ts", n_permutations=0)
    test_raw = simulate_calibration_raw(60.0, np.random.default_rng(8), n_channels=16, sfreq=256.0)
    return model, test_raw


def _markers(raw):
    out = []
    for label in ("error", "correct"):
        out += [(s, label) for s in marker_samples(raw, label)]
    return sorted(out)


def test_online_matches_offline_chain(calibrated):
    model, raw = calibrated
    es = extract_epochs([raw], model.filter, model.epochs, "error", "correct", model.ch_names)
    # epochs come in time order; those in the first seconds are withheld (warm-up)
    kept = [s for s, _ in _markers(raw) if s / raw.info["sfreq"] >= WARMUP_SECONDS]
    offline = dict(zip(kept, model.p_error(es.X).tolist(), strict=True))

    t0 = 1000.25
    sfreq = raw.info["sfreq"]
    data = raw.get_data() * 1e6
    ts = t0 + np.arange(data.shape[1]) / sfreq
    dec = OnlineDecoder(model)
    markers = _markers(raw)
    rng = np.random.default_rng(3)
    decisions: list[Decision] = []
    pos, next_marker = 0, 0
    while pos < data.shape[1]:
        n = int(rng.integers(1, 90))
        dec.push(data[:, pos : pos + n], ts[pos : pos + n])
        pos += n
        # markers arrive a little after their samples, as on LSL
        while next_marker < len(markers) and markers[next_marker][0] < pos - 20:
            s = markers[next_marker][0]
            dec.add_marker(int(s), t0 + s / sfreq)
            next_marker += 1
        decisions += dec.poll()
    assert len(decisions) == len(markers)
    assert {d.reason for d in decisions if d.p_error is None} == {"warm-up"}
    decisions = [d for d in decisions if d.reason is None]
    assert (
        len(decisions) == len(offline) == es.counts["error"]["used"] + es.counts["correct"]["used"]
    )
    got = {d.move_id: d.p_error for d in decisions}
    np.testing.assert_allclose([got[s] for s in offline], list(offline.values()), rtol=1e-9)
    d = decisions[0]
    assert d.window_end == pytest.approx(d.marker_time + model.epochs.tmax)


def test_waits_for_window_then_times_out(calibrated):
    model, raw = calibrated
    data = raw.get_data()[:, :512] * 1e6
    ts = np.arange(512) / 256.0
    dec = OnlineDecoder(model)
    dec.push(data[:, :100], ts[:100])
    dec.add_marker(1, 0.2)  # window 0.2-1.0 s needs samples up to 256
    assert dec.poll() == []
    assert dec.expire(now=0.5, timeout=1.0) == []
    dec.push(data[:, 100:200], ts[100:200])
    assert dec.poll() == []
    (d,) = dec.expire(now=2.5, timeout=1.0)
    assert d == Decision(1, None, "timeout", 0.2, 0.2 + model.epochs.tmax)
    assert dec.pending == 0


def test_gap_rejection_late_and_bad_chunks(calibrated):
    model, _raw = calibrated
    n_ch = len(model.ch_names)
    rng = np.random.default_rng(0)
    dec = OnlineDecoder(model, buffer_seconds=5.0)
    dec.push(rng.normal(0, 5, (n_ch, 256 * 6)), -6 + np.arange(256 * 6) / 256.0)  # warm-up
    ts = np.arange(256) / 256.0
    dec.push(rng.normal(0, 5, (n_ch, 256)), ts)
    # 0.5 s of samples missing from the stream
    dec.push(rng.normal(0, 5, (n_ch, 256)), 1.5 + ts)
    dec.add_marker(1, 0.5)
    (d,) = dec.poll()
    assert d.reason == "gap" and d.p_error is None
    big = rng.normal(0, 5, (n_ch, 512))
    # an artefact on one picked channel (on every channel the average reference removes it)
    big[model.ch_names.index(model.epochs.picks[0]), 300] += 5000.0
    dec.push(big, 2.5 + np.arange(512) / 256.0)
    dec.add_marker(2, 2.5 + 250 / 256.0)
    (d,) = dec.poll()
    assert d.reason == "rejected: amplitude"
    dec.push(rng.normal(0, 5, (n_ch, 256 * 12)), 4.5 + np.arange(256 * 12) / 256.0)
    dec.add_marker(3, 0.1)  # long gone from a 5 s buffer
    (d,) = dec.poll()
    assert d.reason == "late"
    with pytest.raises(DecoderInputError, match="channels"):
        dec.push(np.zeros((n_ch + 1, 4)), 20 + np.arange(4) / 256)
    with pytest.raises(DecoderInputError, match="timestamps"):
        dec.push(np.zeros((n_ch, 4)), np.arange(3))
    with pytest.raises(DecoderInputError, match="backwards"):
        dec.push(np.zeros((n_ch, 4)), np.arange(4) / 256.0)
