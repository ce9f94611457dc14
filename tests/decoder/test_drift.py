"""The score-drift checks: quiet while the scores are calibration's, firing when they move."""

from __future__ import annotations

import glob

import numpy as np
import pytest
from scipy.special import expit

from decoder.drift import ScoreDriftMonitor, labelled_drift, labelled_drift_warning, mixture_drift

#: A calibration's score model (log-odds per class), as ``decoder.metrics.score_model`` keeps it.
REFERENCE = {"mean_error": -0.5, "mean_correct": -2.5, "sd": 1.5, "n_error": 60, "n_correct": 240}


def _scores(rng, n, pi, shift=(0.0, 0.0), scale=1.0):
    """P(error) of ``n`` moves, a share ``pi`` errors, each class's log-odds moved by ``shift``
    (error, correct) SDs and spread ``scale``."""
    y = rng.random(n) < pi
    mean = np.where(y, REFERENCE["mean_error"], REFERENCE["mean_correct"])
    mean = mean + np.where(y, shift[0], shift[1]) * REFERENCE["sd"]
    s = mean + scale * REFERENCE["sd"] * rng.standard_normal(n)
    return expit(s), y


@pytest.mark.parametrize("pi", [0.05, 0.25, 0.6])
def test_mixture_check_is_quiet_on_calibrations_scores_whatever_the_error_share(rng, pi):
    fired = 0
    for _ in range(40):
        p, _ = _scores(rng, 300, pi)
        test = mixture_drift(p, REFERENCE)
        fired += test.drifted
        assert test.pi is not None
    assert fired == 0


def test_mixture_check_fires_on_scores_that_fit_no_mix_of_the_classes(rng):
    p, _ = _scores(rng, 200, 0.3, (-2 / 3, 2 / 3), 0.2)  # every epoch flattened to one value
    narrow = mixture_drift(p, REFERENCE)
    assert narrow.drifted and narrow.spread < 0.6 and "narrowed" in narrow.describe()
    p, _ = _scores(rng, 200, 0.3, shift=(2.0, 2.0))  # beyond the error class's mean
    beyond = mixture_drift(p, REFERENCE)
    assert beyond.drifted and beyond.shift_sd > 0 and "towards error" in beyond.describe()


def test_labelled_check_names_the_class_that_moved(rng):
    quiet = [labelled_drift(*_scores(rng, 400, 0.25), REFERENCE) for _ in range(30)]
    assert not any(t.drifted for tests in quiet for t in tests.values())
    p, y = _scores(rng, 400, 0.25, shift=(-1.2, 0.0))  # the error response faded
    tests = labelled_drift(p, y, REFERENCE)
    assert tests["error"].drifted and not tests["correct"].drifted
    warning = labelled_drift_warning(p, y, REFERENCE, 0.2)
    assert "error epochs' scores moved -1." in warning and "recalibrate" in warning
    assert labelled_drift_warning(*_scores(rng, 400, 0.25), REFERENCE, 0.2) is None


def test_a_short_calibration_is_not_mistaken_for_a_drift(rng):
    """The same shift of 0.7 SD is a drift against 1,000 calibration epochs per class, not
    against 15 (its class means are that uncertain)."""
    p, y = _scores(rng, 400, 0.3, shift=(-0.7, 0.0))
    big = {**REFERENCE, "n_error": 1000, "n_correct": 1000}
    small = {**REFERENCE, "n_error": 15, "n_correct": 60}
    assert labelled_drift(p, y, big)["error"].drifted
    assert not labelled_drift(p, y, small)["error"].drifted


def test_monitor_pairs_truth_and_decisions_in_either_order_and_warns_once(rng):
    monitor = ScoreDriftMonitor(REFERENCE)
    p, y = _scores(rng, 150, 0.3)
    for k in range(150):  # stationary: truth first for even moves, the decision first else
        if k % 2:
            assert monitor.update(k, p[k]) is None and monitor.add_truth(k, y[k]) is None
        else:
            assert monitor.add_truth(k, y[k]) is None and monitor.update(k, p[k]) is None
    assert monitor.n_labelled == 150 and monitor.episodes == []
    p, y = _scores(rng, 150, 0.3, shift=(-1.5, 0.0))
    warnings = []
    for k in range(150, 300):
        warnings += [w for w in (monitor.add_truth(k, y[k - 150]), monitor.update(k, p[k - 150]))
                     if w]  # fmt: skip
    assert len(warnings) == 1 and "labelled moves drifted" in warnings[0]
    report = monitor.report()
    assert [e["check"] for e in report["episodes"]] == ["labelled"]
    assert report["last_labelled"]["error"]["drifted"]


@pytest.mark.slow  # two calibrations on simulated recordings
def test_evaluate_warns_when_the_subjects_errp_changed():
    from app.synth.signal import simulate_calibration_raw
    from decoder.calibration import calibrate, evaluate

    def recording(seconds, seed, **kw):
        return simulate_calibration_raw(seconds, np.random.default_rng(seed), n_channels=16,
                                        sfreq=256.0, **kw)  # fmt: skip

    model, _ = calibrate([recording(480.0, 1)], "error", "correct", n_permutations=0)
    same = evaluate(model, [recording(300.0, 2)])
    assert "warning" not in same and not any(t["drifted"] for t in same["score_drift"].values())
    later = evaluate(model, [recording(300.0, 2, errp_neg_latency=0.35, errp_pos_latency=0.45)])
    assert later["score_drift"]["error"]["drifted"] and "scores drifted" in later["warning"]


@pytest.mark.slow
@pytest.mark.realdata
def test_evaluate_on_real_p300_sessions(shared_data):
    """Subject 2's second session: its targets' scores moved (the warning fires); subject 1's
    later files of the same session: nothing moved (it stays quiet)."""
    from decoder.calibration import calibrate, evaluate, read_all

    root = shared_data / "eeg-notebooks-p300"
    s1 = sorted(glob.glob(str(root / "subject1-session1" / "*.csv")))
    s2a = sorted(glob.glob(str(root / "subject2" / "session1" / "*.csv")))
    s2b = sorted(glob.glob(str(root / "subject2" / "session2" / "*.csv")))
    model, _ = calibrate(read_all(s2a), "2", "1", n_permutations=0)
    assert "scores drifted" in evaluate(model, read_all(s2b))["warning"]
    model, _ = calibrate(read_all(s1[:3]), "2", "1", n_permutations=0)
    assert "warning" not in evaluate(model, read_all(s1[3:]))
