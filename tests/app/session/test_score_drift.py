"""The online session warns when the decoder's scores drift from calibration, and stays quiet
while they do not.

The whole closed loop runs offline (:func:`app.session.closed_loop.simulate_run`). The drifting
subject is the synthetic subject whose ErrP peaks 150 ms later from the online session on
(calibrated on one response, decoded on another: a changed person, a new task timing); the
stationary subject keeps its response. The session's ground truth feeds the labelled check.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from app.config import SessionConfig
from app.session.closed_loop import simulate_run

pytestmark = pytest.mark.slow  # calibration blocks and online sessions


def _config(seed: int) -> SessionConfig:
    config = SessionConfig()
    return replace(config, seed=seed, decoder=replace(config.decoder, permutations=0))


def _later_errp(subject):
    """The online decoder's EEG is the subject's; the subject's ErrP moved 150 ms later."""
    g = subject.person.generator
    g.params = replace(g.params, errp_neg_latency=0.40, errp_pos_latency=0.50)
    return subject


def _warnings(folder: Path) -> list[dict]:
    events = [json.loads(line) for line in (folder / "online_log.jsonl").read_text().splitlines()]
    return [e for e in events if e["event"] == "warning" and "drifted" in e["message"]]


def test_a_drifting_subject_is_warned_about(tmp_path: Path) -> None:
    # Trajectory 3: on trajectory 1 the learner converges in 20-40 moves, before the labelled
    # check has the 10 error moves it needs to judge anything.
    config = _config(0)
    config = replace(config, task=replace(config.task, trajectory=3))
    s = simulate_run(config, snr=1.0, n_channels=16, out=tmp_path, online_eeg=_later_errp)
    drift = s["score_drift"]
    assert [e["check"] for e in drift["episodes"]] == ["labelled"]
    assert drift["last_labelled"]["error"]["drifted"]
    assert drift["last_labelled"]["error"]["shift_sd"] < -1.0  # errors now look correct
    (warning,) = _warnings(tmp_path)
    assert "error moves' scores moved" in warning["message"] and "recalibrate" in warning["message"]


def test_a_stationary_subject_is_not(tmp_path: Path) -> None:
    s = simulate_run(_config(8), snr=0.8, n_channels=16, out=tmp_path)
    drift = s["score_drift"]
    assert s["moves"] > 200 and drift["labelled_moves"] == s["decoded_moves"]
    assert drift["episodes"] == [] and _warnings(tmp_path) == []
    assert not any(t["drifted"] for t in drift["last_labelled"].values())
