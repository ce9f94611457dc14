"""``evaluate --online``: an online session's decisions scored after the fact."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demonstrations import load_trajectory
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import GridWorld
from app.analysis.scoring import score_online
from app.errors import UserError
from app.recording.xdf_writer import XdfWriter, description_xml
from app.streams.markers import MoveMarker, format_move


def _recording(path, rng: np.random.Generator, n: int = 60, with_truth: bool = True):
    """Moves along and off trajectory 1, decisions that separate the classes imperfectly."""
    world = GridWorld()
    rule = TrajectoryErrPModel(world, load_trajectory(1, world))
    states = rng.integers(0, world.n_states, n)
    actions = rng.integers(0, 4, n)
    truth = np.array([rule.is_error(int(s), int(a)) for s, a in zip(states, actions, strict=True)])
    p = np.clip(np.where(truth, 0.7, 0.3) + rng.normal(0, 0.2, n), 0, 1)
    t = 100.0 + 1.5 * np.arange(n)
    w = XdfWriter(path)
    w.add_stream(1, description_xml("s-moves", "Markers", ["m"], 0.0, "string"))
    w.add_stream(2, description_xml("s-errp", "ErrP", ["move_id", "p_error"], 0.0, "double64"))
    markers = []
    for k, (s, a) in enumerate(zip(states, actions, strict=True)):
        x, y = world.coords(int(s))
        markers.append([format_move(MoveMarker(k, int(s), int(a), x, y))])
    w.write_strings(1, markers, list(t))
    p_out = p.copy()
    p_out[3] = np.nan  # one undecodable move
    w.write_numeric(2, np.column_stack([np.arange(n), p_out]), t + 0.9, "double64")
    if with_truth:
        w.add_stream(3, description_xml("s-truth", "Markers", ["m"], 0.0, "string"))
        w.write_strings(3, [["error" if e else "correct"] for e in truth], list(t))
    w.close()
    return truth, p


def test_online_scores_match_sklearn(tmp_path, rng: np.random.Generator) -> None:
    from sklearn.metrics import balanced_accuracy_score, roc_auc_score

    path = tmp_path / "rec.xdf"
    truth, p = _recording(path, rng)
    result = score_online(path, threshold=0.5)
    keep = np.arange(truth.size) != 3
    assert result["labels"] == "truth"
    assert (result["moves"], result["decided"], result["undecoded"]) == (60, 59, 1)
    assert result["auc"] == pytest.approx(roc_auc_score(truth[keep], p[keep]))
    assert result["balanced_accuracy"] == pytest.approx(
        balanced_accuracy_score(truth[keep], p[keep] >= 0.5)
    )
    assert np.sum(result["confusion"]) == 59
    # The protocol's rule gives the same labels as the subject here (it is its model).
    assert score_online(path, threshold=0.5, labels="rule")["auc"] == result["auc"]


def test_rule_when_there_is_no_truth(tmp_path, rng: np.random.Generator) -> None:
    path = tmp_path / "rec.xdf"
    _recording(path, rng, with_truth=False)
    assert score_online(path, threshold=0.5)["labels"] == "rule"
    with pytest.raises(UserError, match="no truth labels"):
        score_online(path, threshold=0.5, labels="truth")
    (tmp_path / "junk.xdf").write_bytes(b"XDF:junk")
    with pytest.raises(UserError, match=r"junk\.xdf"):
        score_online(tmp_path / "junk.xdf", threshold=0.5)
