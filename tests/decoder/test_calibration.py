"""calibrate / evaluate end to end: synthetic subject, scores, CLI, real P300 data."""

from __future__ import annotations

import json
from pathlib import Path

import mne
import numpy as np
import pytest

from app.cli import main
from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate
from decoder.dataset import marker_samples
from decoder.metrics import (
    auc_delong,
    auc_difference_z,
    auc_of_labels,
    choose_threshold,
    rates,
    score_model,
)
from decoder.online import OnlineDecoder
from decoder.persistence import load_model
from decoder.significance import USABLE_BALANCED_ACCURACY


def test_delong_interval_and_thresholds():
    rng = np.random.default_rng(1)
    y = np.r_[np.ones(60), np.zeros(240)].astype(int)
    p = rng.normal(size=300) + 1.0 * y
    auc, lo, hi = auc_delong(y, p)
    # the Mann-Whitney AUC computed by brute force
    brute = np.mean([(a > b) + 0.5 * (a == b) for a in p[y == 1] for b in p[y == 0]])
    assert auc == pytest.approx(brute)
    assert lo < auc < hi and 0.05 < hi - lo < 0.2
    # the AUC evaluate's permutation test draws per rotation is DeLong's exactly, ties included
    tied = np.round(p, 1)
    auc_of = auc_of_labels(tied)
    shuffle = np.random.default_rng(2)
    for y_rot in [y, *(shuffle.permutation(y) for _ in range(20))]:
        assert auc_of(y_rot) == auc_delong(y_rot, tied)[0]
    assert np.isnan(auc_of(np.zeros(300, int)))
    # bootstrap standard error agrees with DeLong's to within 20 %
    boot = []
    for _ in range(300):
        i = rng.integers(0, 300, 300)
        boot.append(auc_delong(y[i], p[i])[0])
    assert (hi - lo) / (2 * 1.96) == pytest.approx(np.std(boot), rel=0.2)
    t = choose_threshold(y, p)
    assert rates(y, p, t)["balanced_accuracy"] >= rates(y, p, np.median(p))["balanced_accuracy"]
    t90 = choose_threshold(y, p, target_specificity=0.9)
    assert rates(y, p, t90)["specificity"] >= 0.9


@pytest.fixture(scope="module")
def synthetic_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    train = simulate_calibration_raw(600.0, np.random.default_rng(11))
    test = simulate_calibration_raw(300.0, np.random.default_rng(12))
    train.save(d / "train_raw.fif", verbose=False)
    test.save(d / "test_raw.fif", verbose=False)
    return d, test


@pytest.mark.slow  # ten minutes of EEG through the CLI, ~6 s of CPU
def test_cli_calibrate_then_evaluate_synthetic(synthetic_files, capsys):
    """Ten minutes of calibration, five of held-out data: the online AUC requirement.

    Without the permutation test (its 20 rotations would redo the cross-validation 20 times on
    ten minutes of data): the CLI's default rotations are the next test's.
    """
    d, test = synthetic_files
    model_path = d / "subject.errp"
    rc = main([
        "calibrate", str(d / "train_raw.fif"), "--error-marker", "error",
        "--correct-marker", "correct", "--out", str(model_path), "--classifier", "xdawn2_ts",
        "--permutations", "0",
    ])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "AUC" in out and "warning" not in out and "status: usable" in out
    assert "no permutation test" in out and "permutation p =" not in out  # no made-up p
    summary = json.loads((d / "subject.errp.json").read_text())
    assert summary["usable"] is True and summary["status"] == "usable"
    assert summary["significance_test"].startswith("none")
    op = summary["operating_point"]
    assert op["sensitivity_ci95"][0] < op["sensitivity"] < op["sensitivity_ci95"][1]
    assert op["n_error"] == summary["epochs"]["error"]["used"]
    sm = summary["score_model"]  # the agent's soft-evidence prior: out-of-fold log-odds
    assert sm["mean_error"] > sm["mean_correct"] and sm["sd"] > 0
    assert sm["n_error"] == op["n_error"]
    assert summary["filter"]["notch"] == 50.0  # the synthetic subject's mains, from the data
    assert summary["epochs"]["error"]["used"] > 50
    assert {"auc", "auc_ci95", "balanced_accuracy", "sensitivity", "specificity"} <= set(summary)
    assert (d / "subject.errp.png").stat().st_size > 10_000
    rc = main(["evaluate", str(model_path), str(d / "test_raw.fif"), "--out", str(d / "ev.json")])
    assert rc == 0
    ev = json.loads((d / "ev.json").read_text())
    assert {"auc", "balanced_accuracy", "sensitivity", "specificity", "epochs", "rejected"} <= set(
        ev
    )

    # The online decoder on the held-out recording: the requirement is AUC >= 0.85.
    model = load_model(model_path)
    dec = OnlineDecoder(model)
    data, sfreq = test.get_data() * 1e6, test.info["sfreq"]
    truth = {}
    for label in ("error", "correct"):
        for s in marker_samples(test, label):
            dec.add_marker(int(s), s / sfreq)
            truth[int(s)] = int(label == "error")
    decisions = []
    for a in range(0, data.shape[1], 64):
        dec.push(data[:, a : a + 64], np.arange(a, min(a + 64, data.shape[1])) / sfreq)
        decisions += dec.poll()
    decided = [x for x in decisions if x.p_error is not None]
    assert len(decided) == ev["epochs"]["error"] + ev["epochs"]["correct"]
    assert ev["status"] == "usable" and "warning" not in ev
    y = np.array([truth[x.move_id] for x in decided])
    p = np.array([x.p_error for x in decided])
    online_auc = auc_delong(y, p)[0]
    assert online_auc == pytest.approx(ev["auc"], abs=1e-9)
    assert online_auc >= 0.85


def test_cli_default_rotations_call_a_clear_subject_usable(tmp_path, capsys):
    """The CLI's default significance test: 1000 label rotations, none as good as the real ones.

    On two minutes of a clear subject (SNR 2); the rotations reuse everything that does not
    depend on the labels, so they cost less than the cross-validation.
    """
    raw = simulate_calibration_raw(120.0, np.random.default_rng(12), n_channels=16, sfreq=256.0,
                                   snr=2.0)  # fmt: skip
    raw.save(tmp_path / "clear_raw.fif", verbose=False)
    rc = main([
        "calibrate", str(tmp_path / "clear_raw.fif"), "--error-marker", "error",
        "--correct-marker", "correct", "--out", str(tmp_path / "c.errp"),
        "--classifier", "xdawn2_ts",
    ])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "status: usable (permutation p = 0.001)" in out, out
    summary = json.loads((tmp_path / "c.errp.json").read_text())
    assert summary["significance_test"].startswith("1000 within-recording label rotations")
    assert summary["p_value"] == pytest.approx(1 / 1001)  # no rotation beat the real labels
    assert summary["usable"] is True and summary["status"] == "usable"


def test_chance_data_is_flagged_unusable():
    raws = [
        simulate_calibration_raw(150.0, np.random.default_rng(s), n_channels=16, sfreq=256.0,
                                 snr=0.0)
        for s in (1, 2)
    ]  # fmt: skip
    model, report = calibrate(raws, "error", "correct", classifier="xdawn2_ts")
    assert report["usable"] is False and report["status"] == "unusable"
    assert report["p_value"] >= 0.05
    assert "not usable" in report["warning"]
    assert report["cv"] == "leave-one-recording-out"
    assert model.metrics["usable"] is False


def test_cli_bad_input_one_line(synthetic_files, tmp_path, capsys):
    d, _ = synthetic_files
    rc = main([
        "calibrate", str(d / "test_raw.fif"), "--error-marker", "2", "--correct-marker", "1",
        "--out", str(tmp_path / "m.errp"),
    ])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "no error marker '2'" in err
    (tmp_path / "fake.errp").write_text("not a model")
    rc = main(["evaluate", str(tmp_path / "fake.errp"), str(d / "test_raw.fif"), "--out", "x"])
    err = capsys.readouterr().err
    assert rc == 2 and "not an errp-irl model" in err and err.count("\n") == 1


def _subject1(shared_data):
    files = sorted((shared_data / "eeg-notebooks-p300" / "subject1-session1").glob("*.csv"))
    assert len(files) == 6
    return files


#: Label rotations of the real-data CLI test: the default (each costs two matrix products).
REAL_ROTATIONS = 1000


@pytest.mark.slow
@pytest.mark.realdata
def test_real_p300_calibrate_and_evaluate_across_recordings(shared_data, tmp_path, capsys):
    """The CLI on four of subject 1's Muse CSV files, evaluated on the last (held-out) one."""
    files = _subject1(shared_data)
    model_path = tmp_path / "s1.errp"
    rc = main([
        "calibrate", *map(str, files[:4]), "--error-marker", "2", "--correct-marker", "1",
        "--out", str(model_path), "--classifier", "xdawn2_ts",
        "--permutations", str(REAL_ROTATIONS),
    ])  # fmt: skip
    assert rc == 0
    summary = json.loads((tmp_path / "s1.errp.json").read_text())
    assert summary["cv"] == "leave-one-recording-out"
    assert summary["auc"] > 0.7
    # no rotation of the labels within a recording scores as high as the real labels, and the
    # operating point has the balanced accuracy "usable" asks for
    assert summary["p_value"] == pytest.approx(1 / (REAL_ROTATIONS + 1))
    assert summary["balanced_accuracy_lo95"] >= USABLE_BALANCED_ACCURACY
    assert summary["status"] == "usable" and summary["nested_cv"] is True
    model = load_model(model_path)
    assert model.ch_names == ["TP9", "AF7", "AF8", "TP10"]  # Right AUX is not EEG
    assert model.ignored_channels == ["Right AUX"] and model.bad_channels == []
    assert model.epochs.picks == ("TP9", "AF7", "AF8", "TP10")
    rc = main(["evaluate", str(model_path), str(files[5]), "--out", str(tmp_path / "e.json")])
    assert rc == 0
    ev = json.loads((tmp_path / "e.json").read_text())
    assert ev["auc"] > 0.68
    assert ev["epochs"]["error"] + ev["epochs"]["correct"] > 150


@pytest.mark.realdata
def test_real_p300_beats_plain_lda(shared_data):
    """Our default chain beats plain shrinkage LDA, leave-one-recording-out, same epochs.

    On three of subject 1's six recordings, spread over the session (1st, 3rd, 5th): every
    three-file subset keeps a margin of at least 0.044 (0.099 on all six; every subject, nested:
    ``bench/bench_decoder.py --realdata``).
    """
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.pipeline import make_pipeline

    from decoder.calibration import read_all
    from decoder.classifiers import EpochVectorizer, p_error
    from decoder.dataset import extract_epochs
    from decoder.epochs import EpochSettings
    from decoder.preprocessing import FilterSettings

    raws = read_all(_subject1(shared_data)[::2])
    es = extract_epochs(raws, FilterSettings(), EpochSettings(), "2", "1")
    p_peer = np.zeros(len(es.y))
    for g in np.unique(es.groups):
        tr, te = es.groups != g, es.groups == g
        plain = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto")
        lda = make_pipeline(EpochVectorizer(), plain)
        p_peer[te] = p_error(lda.fit(es.X[tr], es.y[tr]), es.X[te])
    # the permutation test decides the verdict, not the AUC: skipped here
    _, report = calibrate(raws, "2", "1", n_permutations=0)
    assert report["auc"] > auc_delong(es.y, p_peer)[0] + 0.03
    assert isinstance(raws[0], mne.io.BaseRaw)


@pytest.mark.slow  # seven default calibrations on real recordings
@pytest.mark.realdata
def test_usable_promise_on_real_next_recordings(shared_data):
    """A "usable" calibration keeps AUC >= 0.65 on the next recording in >= 90 % of cases.

    Subject 1's files k -> k + 1, and subject 2's two cases whose next recording falls below
    0.65 (session 1 file 2 -> 3, and session 1 -> 2, whose response changed sign). The whole
    study (every file k -> k + 1 and the next session, twelve cases: ``bench/bench_heldout.py
    --next``, docs/decoder.md) adds subject 2's other five pairs: none usable, and each of their
    models kept AUC >= 0.65 on the next file (0.655-0.720), so none of them was a broken
    promise. The subset holds both usable cases and every case where "usable" would be one:
    it fails when one of those is called usable, or when no case is.
    """
    import importlib.util

    bench = Path(__file__).resolve().parents[2] / "bench" / "bench_heldout.py"
    spec = importlib.util.spec_from_file_location("bench_heldout", bench)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.ROOT = shared_data / "eeg-notebooks-p300"
    pairs = [p for p in module.next_file_pairs() if p[0].startswith("subject1-session1")]
    pairs += [p for p in module.next_file_pairs() if p[0] in
              ("subject2/session1 2->3", "subject2 session 1->2")]  # fmt: skip
    assert len(pairs) == 7
    res = module.promise_study(pairs=pairs)
    assert res["usable"] >= 2  # the rule is not vacuous here
    assert res["kept"] >= 0.9 * res["usable"]


def test_score_model_is_the_per_class_log_odds_normal_model():
    rng = np.random.default_rng(0)
    y = np.r_[np.ones(400, bool), np.zeros(600, bool)]
    s = np.where(y, 1.0, -0.5) + rng.normal(0, 0.8, y.size)
    sm = score_model(y, 1 / (1 + np.exp(-s)))
    assert sm["mean_error"] == pytest.approx(1.0, abs=0.1)
    assert sm["mean_correct"] == pytest.approx(-0.5, abs=0.1)
    assert sm["sd"] == pytest.approx(0.8, abs=0.05)
    assert (sm["n_error"], sm["n_correct"]) == (400, 600)
    # Probabilities of exactly 0 and 1 are clipped, not infinite.
    assert np.isfinite(score_model(np.array([1, 0, 1, 0]), np.array([1.0, 0.0, 0.9, 0.2]))["sd"])


def test_paired_auc_difference_matches_delong_by_definition(rng):
    """DeLong's paired z from the structural components written out pair by pair."""
    y = (rng.random(80) < 0.3).astype(int)
    a = np.round(y + rng.normal(0, 1, 80), 1)  # ties included
    b = a + 0.5 * y + rng.normal(0, 0.5, 80)
    pos, neg = y == 1, y == 0

    def components(p):
        psi = (p[pos][:, None] > p[neg][None, :]) + 0.5 * (p[pos][:, None] == p[neg][None, :])
        return psi.mean(axis=1), psi.mean(axis=0)

    (a10, a01), (b10, b01) = components(a), components(b)
    s10, s01 = np.cov(np.vstack([a10, b10])), np.cov(np.vstack([a01, b01]))
    contrast = np.array([-1.0, 1.0])
    var = contrast @ s10 @ contrast / pos.sum() + contrast @ s01 @ contrast / neg.sum()
    expected = (b10.mean() - a10.mean()) / np.sqrt(var)
    assert auc_difference_z(y, a, b) == pytest.approx(expected, rel=1e-10)
    assert auc_difference_z(y, b, a) == pytest.approx(-expected, rel=1e-10)
    assert auc_difference_z(y, a, a) == 0.0
    assert auc_difference_z(np.ones(5, int), a[:5], b[:5]) == 0.0
