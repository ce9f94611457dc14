"""Refits in the session: an untrained decoder keeps epochs, learns from labels, and a
candidate that does worse than the running model on held-back epochs is refused."""

from __future__ import annotations

import numpy as np
import pytest

from app.synth.signal import simulate_calibration_raw
from decoder.calibration import calibrate
from decoder.dataset import extract_epochs, marker_samples
from decoder.errors import DecoderInputError
from decoder.online import OnlineDecoder
from decoder.refit import FIRST_FIT_AUC, MIN_PER_CLASS, refit, untrained_model


@pytest.fixture(scope="module")
def session():
    raw = simulate_calibration_raw(150.0, np.random.default_rng(11), n_channels=16, sfreq=256.0)
    model = untrained_model(list(raw.ch_names), raw.info["sfreq"])
    return raw, model


def _decode(model, raw, keep: int = 1000):
    """Every marker of ``raw`` through an online decoder: (decisions, decoder, labels)."""
    sfreq = raw.info["sfreq"]
    data = raw.get_data() * 1e6
    ts = np.arange(data.shape[1]) / sfreq
    labels = {}
    dec = OnlineDecoder(model, keep_epochs=keep)
    for label in ("error", "correct"):
        for s in marker_samples(raw, label):
            dec.add_marker(int(s), s / sfreq)
            labels[int(s)] = int(label == "error")
    decisions = []
    for start in range(0, data.shape[1], 256):
        dec.push(data[:, start : start + 256], ts[start : start + 256])
        decisions += dec.poll()
    return decisions, dec, labels


def _rate(dec: OnlineDecoder) -> float:
    return 1.0 / float(np.diff(dec.epocher.times[:2])[0])


def test_untrained_decoder_keeps_epochs_and_learns_them(session) -> None:
    raw, model = session
    decisions, dec, labels = _decode(model, raw)
    reasons = {d.reason for d in decisions}
    assert reasons <= {"untrained", "warm-up"} and "untrained" in reasons
    assert all(d.p_error is None for d in decisions)
    ids = [d.move_id for d in decisions if d.reason == "untrained"]
    assert sorted(dec.kept) == sorted(ids)
    X = np.stack([dec.kept[i] for i in ids])
    y = np.array([labels[i] for i in ids])
    result = refit(model, X, y, np.ones(len(y), bool), _rate(dec))
    assert result.figures["adopted"] and result.figures["candidate_auc"] >= FIRST_FIT_AUC
    new = result.model
    assert new.pipeline is not None and 0 < new.threshold < 1
    op = new.metrics["operating_point"]
    assert op["n_error"] + op["n_correct"] == len(y)
    assert new.metrics["score_model"]["mean_error"] > new.metrics["score_model"]["mean_correct"]
    # the refit decodes later moves of the same running decoder
    dec.set_model(new)
    again = refit(model, X[:5], y[:5], np.ones(5, bool), _rate(dec))
    assert again.model is None and "fewer than" in again.figures["reason"]
    assert new.p_error(X[:3]).shape == (3,)


def test_refit_refuses_labels_without_signal(session) -> None:
    raw, model = session
    decisions, dec, labels = _decode(model, raw)
    ids = [d.move_id for d in decisions if d.reason == "untrained"]
    X = np.stack([dec.kept[i] for i in ids])
    y = np.random.default_rng(1).permutation([labels[i] for i in ids])
    assert np.bincount(y).min() >= MIN_PER_CLASS
    result = refit(model, X, y, np.ones(len(y), bool), _rate(dec))
    assert result.model is None
    assert result.figures["candidate_auc"] < FIRST_FIT_AUC
    assert "first fit" in result.figures["reason"]


def test_refit_below_the_running_model_is_refused() -> None:
    rng = np.random.default_rng(5)
    train = simulate_calibration_raw(200.0, rng, n_channels=16, sfreq=256.0)
    good, _ = calibrate([train], "error", "correct", classifier="xdawn2_ts", n_permutations=0)
    new = simulate_calibration_raw(120.0, np.random.default_rng(6), n_channels=16, sfreq=256.0)
    es = extract_epochs([new], good.filter, good.epochs, "error", "correct", good.ch_names)
    # A candidate fitted on fewer epochs than the running model, a fifth of their labels
    # wrong, judged out of fold on the same labels: it must not replace the running model.
    y = es.y.copy()
    flip = np.random.default_rng(1).random(len(y)) < 0.2
    y[flip] = 1 - y[flip]
    rate = 1.0 / float(es.times[1] - es.times[0])
    result = refit(good, es.X, y, np.ones(len(y), bool), rate)
    f = result.figures
    assert f["running_auc"] is not None and f["candidate_auc"] is not None, f
    assert result.model is None and f["candidate_auc"] < f["running_auc"]
    assert "below the running model" in f["reason"]


def test_set_model_refuses_another_chain(session) -> None:
    raw, model = session
    dec = OnlineDecoder(model, keep_epochs=10)
    other = untrained_model(list(raw.ch_names)[:-1], raw.info["sfreq"])
    with pytest.raises(DecoderInputError, match="refit model must keep"):
        dec.set_model(other)


def test_unsettled_epochs_are_judged_but_not_learnt_from() -> None:
    raw = simulate_calibration_raw(150.0, np.random.default_rng(12), n_channels=16, sfreq=256.0)
    model = untrained_model(list(raw.ch_names), raw.info["sfreq"])
    decisions, dec, labels = _decode(model, raw)
    ids = [d.move_id for d in decisions if d.reason == "untrained"]
    X = np.stack([dec.kept[i] for i in ids])
    y = np.array([labels[i] for i in ids])
    train = np.arange(len(y)) < len(y) - 12  # the latest not settled yet
    result = refit(model, X, y, np.ones(len(y), bool), _rate(dec), train=train)
    assert result.model is not None
    assert result.figures["epochs"] == int(train.sum())
    op = result.model.metrics["operating_point"]
    assert op["n_error"] + op["n_correct"] == int(train.sum())  # rates from the learnt ones
    # every epoch has the candidate's P(error): out of fold where learnt from, else the fit's
    assert np.isfinite(result.oof_p).all()
    assert np.allclose(result.oof_p[~train], result.model.p_error(X[~train]))
