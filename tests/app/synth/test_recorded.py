"""The recorded subject: pools apart, real epochs played at the moves, the closed loop on them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.errors import UserError
from app.synth.recorded import GUARD_WINDOW, RecordedSubject, split_pools
from app.synth.signal import simulate_calibration_raw

SFREQ = 256.0


@pytest.fixture(scope="module")
def recordings():
    return [
        simulate_calibration_raw(240.0, np.random.default_rng(s), n_channels=16, sfreq=SFREQ,
                                 snr=2.0)
        for s in (41, 42)
    ]  # fmt: skip


def test_pools_share_no_epoch_and_keep_a_guard(recordings):
    pools = split_pools(recordings, "error", "correct")
    guard = (GUARD_WINDOW[1] - GUARD_WINDOW[0]) * SFREQ
    for r in range(len(recordings)):
        cal = [s for e in (True, False) for g, s in pools["calibration"].epochs[e] if g == r]
        onl = [s for e in (True, False) for g, s in pools["online"].epochs[e] if g == r]
        assert cal and onl and not set(cal) & set(onl)
        assert max(cal) + guard <= min(onl)  # no calibration window reaches an online one
    for pool in pools.values():
        assert min(pool.counts().values()) > 5


def test_missing_marker_is_one_line(recordings):
    with pytest.raises(UserError, match=r"no error epoch .*--error-marker"):
        split_pools(recordings, "nope", "correct")


def test_a_move_plays_a_real_epoch_of_its_class_at_its_timestamp(recordings):
    subject = RecordedSubject(recordings, "error", "correct", np.random.default_rng(0),
                              trajectory=None)  # fmt: skip
    subject.read_until(3.0)
    next_error = subject.pools["calibration"].epochs[True][0]
    subject.add_event(5.0, True, move_id=7)
    data, ts = subject.read_until(7.0)
    rec, marker = next_error
    at = int(np.flatnonzero(np.isclose(ts, 5.0))[0])
    source = recordings[rec].get_data(picks=subject.ch_names) * 1e6
    n = int(0.8 * SFREQ)
    np.testing.assert_allclose(data[:, at : at + n], source[:, marker : marker + n])
    assert subject.truth[-1].error and subject.truth[-1].move_id == 7
    assert subject.pool_summary()["calibration"]["played_error"] == 1


@pytest.mark.slow  # a 200-move calibration block and an online session
def test_closed_loop_on_recorded_epochs(recordings):
    from app.config import SessionConfig
    from app.session.closed_loop import simulate_run

    config = SessionConfig()
    config = replace(config, task=replace(config.task, calibration_moves=200))
    subject = RecordedSubject(recordings, "error", "correct", np.random.default_rng(config.seed),
                              trajectory=config.task.trajectory)  # fmt: skip
    summary = simulate_run(config, snr=0.0, person=subject)
    assert summary["calibration"]["cv_auc"] > 0.8
    assert summary["online_auc"] > 0.8 and summary["irl_converged"] is True
    pools = summary["recorded_subject"]["pools"]
    assert pools["online"]["played_error"] + pools["online"]["played_correct"] == summary["moves"]
    assert pools["calibration"]["played_error"] + pools["calibration"]["played_correct"] == 200
