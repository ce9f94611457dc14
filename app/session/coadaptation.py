"""Co-adaptation: the decoder learns from the session's own settled labels, between rollouts.

The in-process decoder keeps the epoch of every decoded move (``keep_epochs``). When the
session core closes an IRL iteration it calls :meth:`CoAdaptation.after_iteration`, which

1. labels the kept epochs whose pair the agent's rate estimate has *settled*: its label
   posterior (:meth:`agent.evidence.EvidenceMemory.label_posterior` — the demonstration's
   prior, a demonstrated pair probably correct and any other probably an error, times the
   decodings' evidence) at most :data:`SETTLED` or at least 1 − :data:`SETTLED`; a pair the
   decodings contradict the demonstration on is doubtful and teaches nothing;
2. when the settled epochs grew enough since the last try (:data:`REFIT_GROWTH`), asks
   :func:`decoder.refit.refit` for a candidate on the latest :data:`MAX_EPOCHS` of them
   (plus the calibration epochs, when there are any), judged on held-back epochs;
3. on adoption, decodes later moves with the new model and replaces the learner's evidence
   with the kept epochs as the new decoder sees them (out of fold for the epochs it was
   fitted on), with the new model's out-of-fold operating point as the prior of the rate
   estimate (:meth:`agent.online.OnlineIRL.reset_evidence`).

It runs at iteration boundaries only (the rollout's last decision is in; the next rollout
is not planned yet), never per move; its cost is bounded by :data:`MAX_EPOCHS` (a fit per
fold and a final fit: about 0.1–0.5 s on one core for a few hundred epochs).

A session without a calibration block starts with :func:`decoder.refit.untrained_model`:
every move is decided ``"untrained"`` (no evidence) until the first fit, which needs
:data:`decoder.refit.MIN_PER_CLASS` settled epochs of each class and an out-of-fold AUC of
:data:`decoder.refit.FIRST_FIT_AUC`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from agent.online import OnlineIRL
    from app.session.core import SessionCore
    from app.session.decoding import InProcessDecoder

#: A pair's label posterior at most this is a settled "correct", at least 1 − this a settled
#: "error". The demonstration's own prior (0.1 on its pairs, 0.9 off them) counts as
#: settled: a session without calibration has nothing else to start from.
SETTLED = 0.12
#: A refit is tried when the settled epochs grew by this share since the last try ...
REFIT_GROWTH = 0.2
#: ... and by at least this many epochs.
REFIT_MIN_NEW = 10
#: The latest settled epochs a refit uses at most (its cost bound).
MAX_EPOCHS = 400
#: Epochs the decoder keeps (the learner's evidence after a refit comes from them).
KEEP_EPOCHS = 3000
#: A decoder fitted in the session (no calibration) whose AUC on held-back epochs falls below
#: this, with this many held-back epochs of each class, is dropped (back to untrained).
CHANCE_AUC = 0.55
CHANCE_HELD_BACK = 10
#: Settled error epochs after which a session that could not fit a first decoder ends as
#: ``decoder-at-chance`` (first fits at snr 0.75–1 came with 8–30 of them).
UNLEARNT_ERRORS = 40


def _auc(y: list[bool], p: list[float]) -> float | None:
    from decoder.refit import rank_auc as auc

    if len(set(y)) < 2:
        return None
    return auc(np.array(y), np.array(p))


class CoAdaptation:
    """Refits the in-process decoder on settled session labels at iteration boundaries.

    Parameters
    ----------
    decoder : InProcessDecoder
        Built with ``keep_epochs``; its model is replaced on adoption.
    irl : agent.online.OnlineIRL
        The learner whose labels teach the decoder and whose evidence follows the decoder.
    belief_of : callable
        ``belief_of(model)``: what the agent is told about a model (the session's rule,
        :func:`app.session.assembly.decoder_belief`).
    base : (ndarray, ndarray), optional
        The calibration block's epochs and labels, in every refit's training set.

    Attributes
    ----------
    records : list of dict
        One per attempt: ``iteration``, ``moves``, the refit's figures, ``window_auc`` (the
        running decoder's AUC against the synthetic subject's truth over the moves since
        the previous attempt, when known) and ``label_accuracy`` (share of settled labels
        that match that truth).
    """

    def __init__(
        self,
        decoder: InProcessDecoder,
        irl: OnlineIRL,
        belief_of: Callable[[Any], Any],
        base: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.decoder = decoder
        self.irl = irl
        self.belief_of = belief_of
        self.base = base
        self.records: list[dict[str, Any]] = []
        self._trained_on: set[int] = set()
        self._tried_at = 0
        self._window_start = 0
        model = decoder.decoder.model
        #: The model a session without calibration started with (``None``: calibrated).
        self.untrained = model if model.pipeline is None else None
        self._session_fitted = False

    def after_iteration(self, core: SessionCore, now: float) -> dict[str, Any] | None:
        """Try a refit if enough new labels settled; the attempt's record, or ``None``.

        A session that started untrained and still has no decoder after
        :data:`UNLEARNT_ERRORS` settled error epochs is stopped as ``decoder-at-chance``:
        the person's responses to the agent's errors are not telling them apart.
        """
        from app.session.state import Ending
        from decoder.refit import refit

        moves = core.moves
        kept = self.decoder.decoder.kept
        memory = self.irl.memory
        post, prior = memory.label_posterior(), memory.label_prior
        ids, labels, settled = [], [], []
        for move_id in kept:
            rec = moves.get(move_id)
            if rec is None:
                continue
            # The demonstration's label, never the decodings' (they would let the running
            # decoder write the labels it is then judged on); the decodings only decide
            # whether it is settled enough to learn from.
            error = bool(prior[rec.state, rec.action] >= 0.5)
            q = post[rec.state, rec.action]
            ids.append(move_id)
            labels.append(int(error))
            settled.append(q >= 1.0 - SETTLED if error else q <= SETTLED)
        n = int(sum(settled))
        if n - self._tried_at < max(REFIT_MIN_NEW, REFIT_GROWTH * self._tried_at):
            return None
        self._tried_at = n
        ids, labels = ids[-MAX_EPOCHS:], labels[-MAX_EPOCHS:]
        train = np.array(settled[-MAX_EPOCHS:])
        X = np.stack([kept[i] for i in ids])
        y = np.array(labels)
        held = np.array([i not in self._trained_on for i in ids])
        online = self.decoder.decoder
        rate = 1.0 / float(np.diff(online.epocher.times[:2])[0])
        base_X, base_y = self.base if self.base is not None else (None, None)
        try:
            result = refit(
                online.model, X, y, held, rate, train=train, base_X=base_X, base_y=base_y
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            # Degenerate epochs (a flat stretch, a singular covariance): the session goes on
            # with the running decoder; the try is recorded.
            record = {"iteration": len(core.iterations), "moves": len(moves),
                      "epochs": len(ids), "adopted": False, "reason": f"failed: {exc}"}  # fmt: skip
            self.records.append(record)
            return record
        record: dict[str, Any] = {
            "iteration": len(core.iterations),
            "moves": len(moves),
            **result.figures,
        }
        truth = [moves[i].truth for i, t in zip(ids, train, strict=True) if t]
        if truth and all(t is not None for t in truth):
            record["label_accuracy"] = float(np.mean(np.array(truth) == y[train].astype(bool)))
        window = [r for r in moves.values() if r.move_id >= self._window_start]
        scored = [r for r in window if r.p_error is not None and r.truth is not None]
        record["window_auc"] = _auc([r.truth for r in scored], [r.p_error for r in scored])
        self._window_start = core.next_move_id
        errors = int(y[train].sum())
        if result.model is not None:
            self._adopt(result, ids, train, core)
            record["threshold"] = result.model.threshold
        elif self._session_fitted and self._at_chance(result.figures, y[held]):
            # A first fit that passed by luck: its decodings are noise the evidence learnt
            # from. Back to untrained, and the agent forgets what that decoder told it.
            self.decoder.set_model(self.untrained)
            self._trained_on = set()
            self._session_fitted = False
            self.irl.reset_evidence(self.belief_of(self.untrained), {})
            record["reason"] += "; the running decoder is at chance on held-back epochs: dropped"
        elif online.model.pipeline is None and errors >= UNLEARNT_ERRORS:
            record["reason"] += (
                f"; no decoder after {errors} error moves: the session stops "
                "(check the montage and the signal)"
            )
            core.stop(now, Ending.DECODER_AT_CHANCE)
        self.records.append(record)
        return record

    @staticmethod
    def _at_chance(figures: dict[str, Any], y_held: np.ndarray) -> bool:
        run = figures.get("running_auc")
        enough = min(int(y_held.sum()), int((1 - y_held).sum())) >= CHANCE_HELD_BACK
        return run is not None and enough and run < CHANCE_AUC

    def _adopt(self, result: Any, ids: list[int], train: np.ndarray, core: SessionCore) -> None:
        model = result.model
        online = self.decoder.decoder
        self.decoder.set_model(model)
        if self.untrained is not None:
            self._session_fitted = True
        self._trained_on = {i for i, t in zip(ids, train, strict=True) if t}
        oof = dict(zip(ids, result.oof_p.tolist(), strict=True))
        kept = online.kept
        others = [i for i in kept if i in core.moves and not np.isfinite(oof.get(i, np.nan))]
        fresh = model.p_error(np.stack([kept[i] for i in others])) if others else []
        p = {**dict(zip(others, map(float, fresh), strict=True)), **{i: v for i, v in oof.items()
                                                        if np.isfinite(v)}}  # fmt: skip
        decodings: dict[tuple[int, int], list[float]] = {}
        for move_id in kept:
            rec = core.moves.get(move_id)
            if rec is not None and move_id in p:
                decodings.setdefault((rec.state, rec.action), []).append(p[move_id])
        self.irl.reset_evidence(self.belief_of(model), decodings)
