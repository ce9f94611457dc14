"""Scoring an online session after the fact: how well did the decoder call the person's moves?

The session's recording holds every move marker (with its id), every decision on the
``ErrP`` stream (same id) and, for the synthetic subject, the ground truth. Labels come from

- ``truth``: the subject's ``error`` / ``correct`` markers, stamped at their move's time;
- ``scripted``: a calibration block's ``scripted-error`` / ``scripted-correct`` labels;
- ``rule``: the protocol's rule — a move is an error when it is not a demonstrated move of the
  trajectory (or walks a demonstrated edge backwards), the same rule the seed's ErrP model
  and the synthetic subject use;

``auto`` takes the first of these the recording has. The decisions are scored as they were
made online (nothing is decoded again).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from app.errors import UserError
from app.streams.markers import (
    CORRECT_LABEL,
    ERROR_LABEL,
    ERRP_TYPE,
    MARKER_TYPE,
    parse_move,
    read_errp_samples,
)

_LABEL_SETS = {
    "truth": {ERROR_LABEL: True, CORRECT_LABEL: False},
    "scripted": {"scripted-error": True, "scripted-correct": False},
}

LABEL_SOURCES = ("auto", "truth", "scripted", "rule")


def _marker_streams(streams: list[dict]) -> list[tuple[list[str], np.ndarray]]:
    out = []
    for s in streams:
        if s["info"]["type"][0] == MARKER_TYPE:
            values = [str(v[0]) for v in s["time_series"]]
            out.append((values, np.asarray(s["time_stamps"], dtype=float)))
    return out


def read_online_session(path: str | Path) -> dict[str, Any]:
    """Moves, decisions and label streams of a session recording (XDF)."""
    import pyxdf

    path = Path(path)
    if not path.is_file():
        raise UserError(f"recording not found: {path}")
    try:
        streams, header = pyxdf.load_xdf(
            str(path), synchronize_clocks=True, dejitter_timestamps=False
        )
    except Exception as exc:  # pyxdf raises many types for a corrupt file
        raise UserError(f"cannot read {path.name} as XDF: {exc}") from None
    from decoder.session_streams import own_streams

    streams = own_streams(streams, header)  # a session file: its own streams only
    moves: dict[int, tuple[float, int, int]] = {}
    labels: dict[str, list[tuple[float, bool]]] = {k: [] for k in _LABEL_SETS}
    for values, stamps in _marker_streams(streams):
        for text, t in zip(values, stamps, strict=True):
            move = parse_move(text)
            if move is not None:
                moves[move.move_id] = (float(t), move.state, move.action)
                continue
            for source, mapping in _LABEL_SETS.items():
                if text in mapping:
                    labels[source].append((float(t), mapping[text]))
    decisions: dict[int, float] = {}
    for s in streams:
        if s["info"]["type"][0] == ERRP_TYPE:
            try:
                found = read_errp_samples(s["time_series"], s["info"]["name"][0])
            except ValueError as exc:
                raise UserError(f"{path.name}: {exc}") from None
            decisions.update({k: math.nan if p is None else p for k, p in found.items()})
    if not moves:
        raise UserError(f"{path.name} holds no move markers: is it a session recording?")
    return {"moves": moves, "decisions": decisions, "labels": labels}


def _match(times: np.ndarray, labelled: list[tuple[float, bool]], tol: float = 0.05):
    """Label per move time (``None`` when no label is within ``tol`` seconds)."""
    out: list[bool | None] = [None] * len(times)
    if not labelled:
        return out
    lt = np.array([t for t, _ in labelled])
    for i, t in enumerate(times):
        j = int(np.argmin(np.abs(lt - t)))
        if abs(lt[j] - t) <= tol:
            out[i] = labelled[j][1]
    return out


def score_online(
    path: str | Path,
    *,
    threshold: float,
    labels: str = "auto",
    trajectory: int = 1,
    trajectories_file: str | None = None,
) -> dict[str, Any]:
    """Score the online decisions of a session recording.

    Parameters
    ----------
    path : str or Path
        The session's ``recording.xdf``.
    threshold : float
        P(error) at or above which a move counts as called an error (the model's).
    labels : {"auto", "truth", "scripted", "rule"}
        Where the labels come from (see the module).
    trajectory, trajectories_file
        The demonstrated trajectory of the ``rule``.

    Returns
    -------
    dict
        Counts, AUC with its 95 % CI, balanced accuracy, sensitivity, specificity and the
        confusion matrix ``[[TN, FP], [FN, TP]]`` at ``threshold``.
    """
    from sklearn.metrics import confusion_matrix

    from decoder.metrics import auc_delong

    if labels not in LABEL_SOURCES:
        raise UserError(f"--labels must be one of {', '.join(LABEL_SOURCES)}, got {labels!r}")
    session = read_online_session(path)
    ids = sorted(session["moves"])
    times = np.array([session["moves"][i][0] for i in ids])
    source = labels
    if labels == "auto":
        source = next((k for k in ("truth", "scripted") if session["labels"][k]), "rule")
    if source == "rule":
        from agent.demonstrations import load_trajectory
        from agent.errp_models import TrajectoryErrPModel
        from agent.gridworld import GridWorld

        world = GridWorld()
        rule = TrajectoryErrPModel(world, load_trajectory(trajectory, world, trajectories_file))
        truth: list[bool | None] = [
            rule.is_error(session["moves"][i][1], session["moves"][i][2]) for i in ids
        ]
    else:
        if not session["labels"][source]:
            raise UserError(f"{Path(path).name} has no {source} labels: try --labels rule")
        truth = _match(times, session["labels"][source])
    p = np.array([session["decisions"].get(i, np.nan) for i in ids])
    known = np.array([t is not None for t in truth])
    decided = np.isfinite(p)
    use = known & decided
    y = np.array([bool(t) for t, k in zip(truth, use, strict=True) if k], dtype=int)
    pu = p[use]
    out: dict[str, Any] = {
        "recording": str(path),
        "labels": source,
        "moves": len(ids),
        "decided": int(decided.sum()),
        "undecoded": int((~decided).sum()),
        "labelled": int(known.sum()),
        "scored": int(use.sum()),
        "errors": int(y.sum()),
        "threshold": float(threshold),
    }
    if y.size == 0 or y.min() == y.max():
        out["warning"] = "both classes are needed to score: no AUC"
        return out
    auc, lo, hi = auc_delong(y, pu)
    called = (pu >= threshold).astype(int)
    cm = confusion_matrix(y, called, labels=[0, 1])
    tn, fp, fn, tp = (int(v) for v in cm.ravel())
    sens = tp / (tp + fn)
    spec = tn / (tn + fp)
    out.update(
        auc=float(auc),
        auc_ci95=[float(lo), float(hi)],
        sensitivity=sens,
        specificity=spec,
        balanced_accuracy=(sens + spec) / 2,
        confusion=[[tn, fp], [fn, tp]],
    )
    return out
