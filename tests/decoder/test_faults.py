"""Decoder-side faults: non-finite samples, bad settings, bad model files, damaged XDF files."""

from __future__ import annotations

import json
import logging

import mne
import numpy as np
import pytest
import skops.io as sio
from decoder_testing import markers_of, write_xdf

from app.cli import main
from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate, evaluate
from decoder.errors import DecoderInputError
from decoder.online import OnlineDecoder
from decoder.persistence import FORMAT, FORMAT_VERSION, _digest, load_model, save_model
from decoder.preprocessing import CausalFilter, FilterSettings
from decoder.readers import read_recording

SFREQ = 256.0


def test_filter_restarts_cleanly_after_a_non_finite_sample():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 20, (4, 3000)) + 500.0
    settings = FilterSettings()
    bad = x.copy()
    bad[2, 1000] = np.nan
    bad[0, 1001] = 1e39  # beyond float32: a float32 stream would carry inf
    f = CausalFilter(settings, SFREQ, np.ones(4, bool))
    y, age = f.process_with_age(bad[:, :1500])
    y2, age2 = f.process_with_age(bad[:, 1500:])
    y, age = np.hstack([y, y2]), np.r_[age, age2]
    assert np.isnan(y[:, 1000:1002]).all() and np.isfinite(y[:, :1000]).all()
    assert list(age[998:1004]) == [998, 999, -1, -1, 0, 1]
    assert f.restarts == 1 and f.non_finite == 2
    # after the restart the output is that of a fresh filter started there
    fresh = CausalFilter(settings, SFREQ, np.ones(4, bool)).process(x[:, 1002:])
    np.testing.assert_allclose(y[:, 1002:], fresh, rtol=1e-12, atol=1e-9)
    # and the NaN at the end of a chunk restarts the next chunk too
    g = CausalFilter(settings, SFREQ, np.ones(4, bool))
    g.process(bad[:, :1001])
    np.testing.assert_allclose(g.process(bad[:, 1001:])[:, 1:], fresh, rtol=1e-12, atol=1e-9)


def test_online_nan_sample_is_a_gap_not_the_end(model_and_test):
    model, test = model_and_test
    rows = [test.ch_names.index(c) for c in model.ch_names]
    data = test.get_data()[rows] * 1e6
    ts = np.arange(data.shape[1]) / SFREQ
    k = int(40.0 * SFREQ)
    data[5, k] = np.nan
    dec = OnlineDecoder(model)
    markers = markers_of(test)
    for s, _ in markers:
        dec.add_marker(s, ts[s])
    out = []
    for a in range(0, data.shape[1], 50):
        dec.push(data[:, a : a + 50], ts[a : a + 50])
        out += dec.poll()
    reasons = {d.move_id: d.reason for d in out}
    n = dec.epocher.n_samples
    touching = [s for s, _ in markers if s <= k < s + n]
    assert touching and all(reasons[s] == "non-finite" for s in touching)
    # the filter restarts after the sample: the next seconds are a warm-up again
    after = [s for s, _ in markers if k < s < k + dec.epocher.warmup]
    assert after and all(reasons[s] == "warm-up" for s in after)
    later = [s for s, _ in markers if s > k + dec.epocher.warmup + n]
    assert all(reasons[s] in (None, "rejected: amplitude") for s in later)
    assert dec.counts["non-finite"] == len(touching) and dec.counts["decoded"] > 20
    # offline evaluate of the same recording: the same epochs are non-finite
    raw = test.copy()
    raw._data[rows[5], k] = np.nan
    ev = evaluate(model, [raw])
    assert ev["non_finite"]["error"] + ev["non_finite"]["correct"] == len(touching)
    decided = sorted((d.move_id, d.p_error) for d in out if d.p_error is not None)
    assert ev["epochs"]["error"] + ev["epochs"]["correct"] == len(decided)


def test_calibrate_and_evaluate_tolerate_a_nan_sample(tmp_path, capsys):
    raw = simulate_calibration_raw(200.0, np.random.default_rng(53), n_channels=16, sfreq=SFREQ)
    raw._data[2, 5000] = np.nan
    raw._data[9, 20000] = np.inf
    _, report = calibrate([raw], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    lost = report["epochs"]["error"]["non_finite"] + report["epochs"]["correct"]["non_finite"]
    assert lost >= 2 and np.isfinite(report["auc"])
    # amplitude rejection alone would have let NaN through: np.ptp(NaN) > limit is False
    path = tmp_path / "nan_raw.fif"
    raw.save(path, verbose=False)
    rc = main(["calibrate", str(path), "--error-marker", "error", "--correct-marker", "correct",
               "--out", str(tmp_path / "m.errp"), "--classifier", "xdawn2_ts",
               "--permutations", "0"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    rc = main(["evaluate", str(tmp_path / "m.errp"), str(path), "--out", str(tmp_path / "e.json")])
    assert rc == 0
    ev = json.loads((tmp_path / "e.json").read_text())
    assert ev["non_finite"]["error"] + ev["non_finite"]["correct"] == lost


def test_evaluate_with_every_epoch_rejected_is_one_line(model_and_test, tmp_path, capsys):
    model, test = model_and_test
    save_model(model, tmp_path / "m.errp")
    raw = test.copy()
    raw._data[:] = np.nan
    raw.save(tmp_path / "dead_raw.fif", verbose=False)
    rc = main(["evaluate", str(tmp_path / "m.errp"), str(tmp_path / "dead_raw.fif"),
               "--out", str(tmp_path / "e.json")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "every epoch was rejected" in err
    assert "non-finite" in err and not (tmp_path / "e.json").exists()


def test_nan_threshold_refused_even_with_a_recomputed_digest(model_and_test, tmp_path):
    model, _ = model_and_test
    good = save_model(model, tmp_path / "m.errp")
    bundle = sio.load(good, trusted=[])
    meta = json.loads(bundle["metadata"])
    meta["threshold"] = float("nan")
    meta_json = json.dumps(meta, sort_keys=True, allow_nan=True)
    forged = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "metadata": meta_json,
        "pipeline": bundle["pipeline"],
        "sha256": _digest(meta_json, bundle["pipeline"]),
    }
    sio.dump(forged, tmp_path / "nan.errp")
    with pytest.raises(DecoderInputError, match="threshold nan is not a probability"):
        load_model(tmp_path / "nan.errp")


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--l-freq", "-1"], "--l-freq -1.0 is not a positive frequency"),
        (["--h-freq", "nan"], "--h-freq must be a finite number"),  # app.cli, every flag
        (["--tmax", "1e6"], "longer than 10 s"),
        (["--tmin", "0.5", "--tmax", "0.2"], "tmax must exceed tmin"),
        (["--reject", "-5"], "--reject -5.0 must be a positive"),
        (["--permutations", "-1"], "--permutations must be 0 or more"),
    ],
)
def test_out_of_range_settings_are_one_line_before_any_work(tmp_path, capsys, args, match):
    rc = main(["calibrate", str(tmp_path / "absent.xdf"), "--error-marker", "2",
               "--correct-marker", "1", "--out", str(tmp_path / "m.errp"), *args])  # fmt: skip
    err = capsys.readouterr().err
    # the file does not exist: the settings were refused before anything was read
    assert rc == 2 and err.count("\n") == 1 and match in err, err


def _session_xdf(path, test, **kwargs):
    data = test.get_data() * 1e6
    ts = 1000.0 + np.arange(test.n_times) / SFREQ
    markers = [(ts[s], lab) for s, lab in markers_of(test)]
    return write_xdf(path, data, ts, SFREQ, list(test.ch_names), markers, **kwargs), ts


def test_truncated_xdf_is_one_line_unless_allowed(model_and_test, tmp_path, capsys):
    _, test = model_and_test
    path, _ = _session_xdf(tmp_path / "full.xdf", test)
    cut = tmp_path / "cut.xdf"
    blob = path.read_bytes()
    cut.write_bytes(blob[: int(len(blob) * 0.6)])
    with pytest.raises(DecoderInputError, match=r"truncated or damaged.*--allow-truncated"):
        read_recording(cut)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out  # pyxdf's own log stays quiet
    raw = read_recording(cut, allow_truncated=True)
    assert 0.4 * test.n_times < raw.n_times < 0.7 * test.n_times
    rc = main(["evaluate", str(tmp_path / "none.errp"), str(cut), "--out", "x.json"])
    assert rc == 2


def test_marker_stream_choice_and_typed_markers_first(model_and_test, tmp_path):
    _, test = model_and_test
    ts = 1000.0 + np.arange(test.n_times) / SFREQ
    pings = [(ts[s], "ping") for s in range(0, test.n_times, 2000)]
    path, _ = _session_xdf(tmp_path / "r.xdf", test, extra_string_streams={"device": pings})
    raw = read_recording(path)
    assert "ping" not in set(raw.annotations.description)  # only the Markers-typed stream
    dev = read_recording(path, marker_stream="device")
    assert set(dev.annotations.description) == {"ping"}
    with pytest.raises(DecoderInputError, match="no marker stream named 'nope'"):
        read_recording(path, marker_stream="nope")


def test_lowercase_eeg_type_is_found(model_and_test, tmp_path):
    _, test = model_and_test
    path, _ = _session_xdf(tmp_path / "r.xdf", test, eeg_type="eeg")  # MNE-LSL's player
    assert read_recording(path).ch_names == test.ch_names


def test_gaps_are_rejected_offline_as_online(model_and_test, tmp_path):
    model, test = model_and_test
    data = test.get_data() * 1e6
    ts = 1000.0 + np.arange(test.n_times) / SFREQ
    k = int(45.0 * SFREQ)
    ts[k:] += 0.5  # half a second of samples lost
    markers = [(ts[s], lab) for s, lab in markers_of(test)]
    path = write_xdf(tmp_path / "gap.xdf", data, ts, SFREQ, list(test.ch_names), markers)
    raw = read_recording(path)
    assert "BAD_gap" in set(raw.annotations.description)
    ev = evaluate(model, [raw])
    offline_gaps = ev["gap"]["error"] + ev["gap"]["correct"]
    rows = [test.ch_names.index(c) for c in model.ch_names]
    dec = OnlineDecoder(model)
    for s, _ in markers_of(test):
        dec.add_marker(s, ts[s])
    out = []
    for a in range(0, test.n_times, 32):
        dec.push(data[rows, a : a + 32], ts[a : a + 32])
        out += dec.poll()
    assert offline_gaps >= 1 and dec.counts["gap"] == offline_gaps
    assert ev["epochs"]["error"] + ev["epochs"]["correct"] == dec.counts["decoded"]


def test_pyxdf_log_is_silenced(tmp_path, caplog, shared_data):
    with caplog.at_level(logging.DEBUG):
        read_recording(shared_data / "xdf-examples/clock_resets.xdf")
    assert not [r for r in caplog.records if r.name.startswith("pyxdf")]


def test_non_finite_csv_values_are_kept_as_gaps(tmp_path):
    n = 2560
    t = 1486223115.0 + np.arange(n) / SFREQ
    eeg = np.random.default_rng(0).normal(0, 10, (n, 5))
    eeg[300, 1] = np.nan
    markers = np.zeros(n)
    markers[[100, 700]] = [1, 2]
    rows = np.column_stack([t, eeg, markers])
    path = tmp_path / "r.csv"
    np.savetxt(path, rows, delimiter=",", header="timestamps,TP9,AF7,AF8,TP10,Right AUX,Marker",
               comments="", fmt="%.6f")  # fmt: skip
    raw = read_recording(path)
    assert np.isnan(raw.get_data()[1, 300]) and mne.pick_types(raw.info, eeg=True).size == 4


def test_channel_going_flat_online_makes_moves_undecodable_as_offline(model_and_test):
    model, test = model_and_test
    rows = [test.ch_names.index(c) for c in model.ch_names]
    raw = test.copy()
    k0, k1 = int(50 * SFREQ), int(70 * SFREQ)
    raw._data[rows[3], k0:k1] = 1e-3  # the electrode came off: a constant 1000 µV
    ev = evaluate(model, [raw])
    offline = ev["flat_channel"]["error"] + ev["flat_channel"]["correct"]
    data = raw.get_data()[rows] * 1e6
    ts = np.arange(raw.n_times) / SFREQ
    dec = OnlineDecoder(model)
    for s, _ in markers_of(raw):
        dec.add_marker(s, ts[s])
    for a in range(0, raw.n_times, 64):
        dec.push(data[:, a : a + 64], ts[a : a + 64])
        if a == k0 + int(5 * SFREQ):
            health = dec.health(seconds=4.0)
            assert health.flags[3] == "flat" and health.bad_channels == [model.ch_names[3]]
        dec.poll()
    assert offline >= 3 and dec.counts["flat channel"] == offline
    assert dec.counts["decoded"] == ev["epochs"]["error"] + ev["epochs"]["correct"]
