"""Units end to end and channel types: the same EEG gives the same P(error) however it comes."""

from __future__ import annotations

import mne
import numpy as np
import pytest
from decoder_testing import markers_of, write_xdf

from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate, evaluate
from decoder.channels import infer_types, type_from_name
from decoder.errors import DecoderInputError
from decoder.online import OnlineDecoder
from decoder.readers import read_recording
from decoder.units import implausible_amplitude, scale_to_uv

SFREQ = 256.0


@pytest.mark.parametrize(
    ("unit", "factor"),
    [
        ("microvolts", 1.0), ("µV", 1.0), ("μV", 1.0), ("uV", 1.0), ("Micro-Volts", 1.0),
        ("", 1.0), (None, 1.0), ("mV", 1e3), ("millivolts", 1e3), ("V", 1e6), ("volts", 1e6),
        ("nV", 1e-3), ("0", 1e6), ("-3", 1e3), ("-6", 1.0), ("+0", 1e6),
    ],
)  # fmt: skip
def test_unit_spellings_and_mne_lsl_codes(unit, factor):
    assert scale_to_uv(unit) == pytest.approx(factor)


def test_unknown_unit_and_implausible_amplitude_are_one_line():
    with pytest.raises(DecoderInputError, match="unknown channel unit 'counts'"):
        scale_to_uv("counts")
    assert implausible_amplitude(np.array([10.0, 12.0]), ["Fz", "Cz"]) is None
    msg = implausible_amplitude(np.array([1e-5, 2e-5]), ["Fz", "Cz"])
    assert "too small" in msg and "\n" not in msg
    assert "too large" in implausible_amplitude(np.array([2e7]), ["Fz"])


def test_types_from_names_win_over_stated_types():
    names = ["Fz", "EOG1", "HEOG", "ECG", "EKG2", "TRG", "Trigger", "sample_index", "Right AUX",
             "EMG_L", "ch3", "EOG Fp1", "STI 014", "Cz"]  # fmt: skip
    stated = ["EEG"] * len(names)
    assert infer_types(names, stated) == [
        "eeg", "eog", "eog", "ecg", "ecg", "stim", "stim", "misc", "misc", "emg", "eeg", "eog",
        "stim", "eeg",
    ]  # fmt: skip
    assert infer_types(["X1", "X2", "X3"], ["eog", "weird", ""]) == ["eog", "misc", "eeg"]
    assert type_from_name("C3") is None


def _online(model, data, ts, markers, units=None):
    dec = OnlineDecoder(model, units=units)
    for s, _ in markers:
        dec.add_marker(s, ts[s])
    out = {}
    for a in range(0, data.shape[1], 32):
        dec.push(data[:, a : a + 32], ts[a : a + 32])
        out.update({d.move_id: d.p_error for d in dec.poll()})
    return out


@pytest.mark.parametrize(("unit", "factor"), [("mV", 1e-3), ("V", 1e-6), ("-3", 1e-3)])
def test_online_units_give_the_same_p_error(model_and_test, unit, factor):
    model, test = model_and_test
    rows = [test.ch_names.index(c) for c in model.ch_names]
    data = test.get_data()[rows] * 1e6
    ts = 100.0 + np.arange(data.shape[1]) / SFREQ
    markers = markers_of(test)
    ref = _online(model, data, ts, markers)
    got = _online(model, data * factor, ts, markers, units=[unit] * len(rows))
    assert got.keys() == ref.keys()
    decided = [k for k, p in ref.items() if p is not None]
    assert len(decided) > 20
    np.testing.assert_allclose([got[k] for k in decided], [ref[k] for k in decided], atol=1e-9)
    # what the live path did before: millivolts pushed as microvolts. Now every channel looks
    # flat (RMS ~0.01 µV), so no move is decoded from it, rather than all called correct.
    wrong = _online(model, data * 1e-3, ts, markers)
    assert all(wrong[k] is None for k in decided)


def _xdf_of(raw, path, unit, factor, extra=None, types=None):
    data = raw.get_data() * 1e6 * factor
    labels = list(raw.ch_names)
    units = [unit] * len(labels)
    if extra is not None:
        for name, row, t in extra:
            data = np.vstack([data, row[None]])
            labels.append(name)
            units.append("")
            types = [*(types or ["EEG"] * (len(labels) - 1)), t]
    ts = 500.0 + np.arange(raw.n_times) / SFREQ
    markers = [(ts[s], lab) for s, lab in markers_of(raw)]
    return write_xdf(path, data, ts, SFREQ, labels, markers, units=units, types=types)


def test_xdf_in_uv_mv_v_and_mne_lsl_code_same_p_error(model_and_test, tmp_path):
    model, test = model_and_test
    results = []
    for unit, factor in (("microvolts", 1.0), ("millivolts", 1e-3), ("V", 1e-6), ("0", 1e-6)):
        raw = read_recording(_xdf_of(test, tmp_path / f"r_{factor}.xdf", unit, factor))
        results.append(evaluate(model, [raw]))
    aucs = [r["auc"] for r in results]
    np.testing.assert_allclose(aucs, aucs[0], atol=1e-9)
    assert {r["confusion"] == results[0]["confusion"] for r in results} == {True}


def test_flat_trigger_typed_eeg_and_counter_do_not_change_p_error(model_and_test, tmp_path):
    model, test = model_and_test
    ref = evaluate(model, [read_recording(_xdf_of(test, tmp_path / "plain.xdf", "uV", 1.0))])
    n = test.n_times
    extra = [
        ("TRG", np.zeros(n), "EEG"),  # DSI-7: a flat trigger channel the driver types EEG
        ("sample_index", np.arange(n, dtype=float), "EEG"),
    ]
    raw = read_recording(_xdf_of(test, tmp_path / "trg.xdf", "uV", 1.0, extra))
    assert raw.get_channel_types()[-2:] == ["stim", "misc"]
    got = evaluate(model, [raw])
    assert got["auc"] == ref["auc"] and got["confusion"] == ref["confusion"]


def test_edf_with_eog_and_ecg_same_p_error(model_and_test, tmp_path):
    model, test = model_and_test
    ref = evaluate(model, [test])
    rng = np.random.default_rng(0)
    aux = mne.io.RawArray(
        rng.normal(0, 200e-6, (2, test.n_times)),
        mne.create_info(["EOG", "ECG"], SFREQ, "eeg"),  # an EDF reader types them EEG
        verbose=False,
    )
    both = test.copy().add_channels([aux], force_update_info=True)
    both.set_annotations(test.annotations)
    path = tmp_path / "with_aux.edf"
    mne.export.export_raw(path, both, physical_range=(-5000.0, 5000.0), verbose=False)
    back = read_recording(path)
    assert back.get_channel_types()[-2:] == ["eog", "ecg"]
    plain = tmp_path / "plain.edf"
    mne.export.export_raw(plain, test, physical_range=(-5000.0, 5000.0), verbose=False)
    want = evaluate(model, [read_recording(plain)])
    got = evaluate(model, [back])
    assert got["auc"] == pytest.approx(want["auc"], abs=1e-9)
    assert got["confusion"] == want["confusion"]
    assert abs(want["auc"] - ref["auc"]) < 0.01  # EDF's 16-bit resolution, nothing more


def test_calibration_excludes_bad_and_non_eeg_channels(tmp_path):
    raw = simulate_calibration_raw(150.0, np.random.default_rng(41), n_channels=16, sfreq=SFREQ)
    rng = np.random.default_rng(1)
    data = raw.get_data()
    data[3] = 5e-6  # flat electrode (a constant offset)
    data[7] += rng.normal(0, 160e-6, raw.n_times)  # 160 µV SD: very noisy
    raw._data = data
    raw.info["bads"] = [raw.ch_names[10]]
    eog = mne.io.RawArray(rng.normal(0, 50e-6, (1, raw.n_times)),
                          mne.create_info(["VEOG"], SFREQ, "eog"), verbose=False)  # fmt: skip
    raw.add_channels([eog], force_update_info=True)
    model, report = calibrate([raw], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    names = raw.ch_names
    assert set(model.bad_channels) == {names[3], names[7], names[10]}
    assert model.ignored_channels == ["VEOG"]
    assert model.ch_names == [n for i, n in enumerate(names[:16]) if i not in (3, 7, 10)]
    assert report["channel_quality"]["recording 1"]["bad_channels"] == [names[3], names[7]]


def test_wrong_unit_is_refused_before_calibration():
    raw = simulate_calibration_raw(60.0, np.random.default_rng(2), n_channels=16, sfreq=SFREQ)
    raw._data = raw.get_data() * 1e-6  # microvolt numbers stored as if they were volts
    with pytest.raises(DecoderInputError, match=r"too small for EEG.*check the unit"):
        calibrate([raw], "error", "correct", n_permutations=0)


def test_in_memory_raw_with_a_counter_typed_eeg(model_and_test):
    """A Raw built from a stream types every channel EEG; the counter still stays out."""
    _, test = model_and_test
    info = mne.create_info(["sample_index"], SFREQ, "eeg")
    counter = mne.io.RawArray(np.arange(test.n_times)[None] * 1e-6, info, verbose=False)
    raw = test.copy().add_channels([counter], force_update_info=True)
    model, report = calibrate([raw], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    assert "sample_index" not in model.ch_names and report["ignored_channels"] == ["sample_index"]
