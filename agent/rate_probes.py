"""Active queries for weak decoders: the expected information of one more decoding.

The online learner decides each pair of its expert path from that pair's decodings *and*
from its estimate of the decoder's rates (:mod:`agent.evidence`). With a weak decoder the
rates are the weak point: the sensitivity is estimated only from decodings of errors, which
the learner sees rarely (pairs off the demonstration, decoded once or twice), so at 60 % a
run can end with an estimate of 0.52 — and a quiet decoding, whose evidence for "correct" is
log((1 − ŝe) / ŝp), then moves a correct pair by a third of what it should.

**What one decoding is worth.** Two kinds of information, both about the labels the learner
decides on, in nats:

* *about its own pair*: the mutual information between the decoding and the pair's label,
  H(P(alarm)) − E H(P(alarm | label)), with P(error) the pair's posterior and the rates in
  use;
* *about every pair of the expert path, through the rates*: a pair's log-odds L depends on
  the rates (∂L/∂ŝe = k / ŝe − (n − k) / (1 − ŝe) for n decodings with k alarms), so a
  rate's posterior variance v leaves the pair's label with about ½ v p (1 − p) (∂L/∂θ)²
  nats of uncertainty (p its posterior); a decoding that shrinks v to v′ removes
  ½ (v − v′) p (1 − p) (∂L/∂θ)² of it, summed over the path's pairs.

v comes from the observed information of the rate estimate (Louis' formula: the
complete-data information of the EM's responsibility-weighted decodings minus the missing
information of labels the EM is unsure of, plus the calibration epochs of the prior) — a
correct pair decoded a hundred times with an uncertain label *removes* information about the
sensitivity, so the estimate is looser than its decoding count says. One decoding of a
pair whose label posterior P(error) under the demonstration's prior is r adds
r² / (se (1 − se)) to the sensitivity's information and (1 − r)² / (sp (1 − sp)) to the
specificity's (its complete-data information, discounted by the uncertainty of its label).
With a score model the parameters are the two class means of the scores instead.

**The choice.** A watched rollout is one contiguous piece of moves after a placement
(:mod:`agent.online`). It may be extended by one *probe*: a move off the demonstration into
the piece's first cell (the agent is placed one cell earlier) or out of its last cell. The
candidate of most information is shown when it carries more than the piece's own moves do
on average (:meth:`RateInformation.worth_showing`). Probes are worth most when the rate
estimate is loose and many pairs are still open, and stop by themselves as the estimate
firms up; with 70–80 % decoders few or none are ever shown.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

from agent.decoder_belief import score
from agent.evidence import RATE_EPS, EvidenceMemory

__all__ = ["RateInformation", "probe_candidates"]


def _clip(v: float) -> float:
    return min(max(float(v), RATE_EPS), 1.0 - RATE_EPS)


def _h(p: float) -> float:
    """Binary entropy in nats."""
    p = min(max(p, 1e-12), 1 - 1e-12)
    return -(p * math.log(p) + (1 - p) * math.log(1 - p))


class RateInformation:
    """Expected information of one decoding of a pair, about the labels (module docstring).

    Parameters
    ----------
    memory : EvidenceMemory
        The decodings, the rates in use and the demonstration's label prior.
    path : sequence of (int, int)
        The pairs whose labels the learner has to decide (its expert path).
    """

    def __init__(self, memory: EvidenceMemory, path: Sequence[tuple[int, int]]) -> None:
        self.memory = memory
        b = memory.effective_belief
        self._belief = b
        self._label = memory.label_posterior()
        self._posterior = memory.posterior()
        self._decodings = memory.pair_decodings()
        decoded = [k for k, v in self._decodings.items() if v]
        if b.score_model is None:
            self._se, self._sp = _clip(b.sensitivity), _clip(b.specificity)
        info = self._prior_information()
        for k in decoded:
            r = float(self._label[k])
            info += self._complete_information(k, r) - r * (1 - r) * self._class_score(k) ** 2
        self.var = 1.0 / np.maximum(info, self._prior_information())
        # ½ Σ p (1 − p) (∂L/∂θ)² over the path: label entropy per unit of rate variance.
        self._sensitivity_of_path = np.zeros_like(self.var)
        for k in dict.fromkeys(path):
            p = float(self._posterior[k])
            self._sensitivity_of_path += 0.5 * p * (1 - p) * self._gradient(k) ** 2

    # --- the rate model -------------------------------------------------------------------
    def _prior_information(self) -> np.ndarray:
        b = self._belief
        if b.score_model is None:
            se, sp = self._se, self._sp
            return np.array(
                [b.n_error / (se * (1 - se)) + 1.0, b.n_correct / (sp * (1 - sp)) + 1.0]
            )
        sd = b.score_model[2]
        return np.array([(b.n_error + 1) / sd**2, (b.n_correct + 1) / sd**2])

    def _counts(self, key: tuple[int, int]) -> tuple[float, float]:
        mem = self.memory
        return float(mem.counts[key]), float(mem.alarms[key])

    def _gradient(self, key: tuple[int, int]) -> np.ndarray:
        """∂(log-odds of the pair) / ∂(rate parameters)."""
        if self._belief.score_model is None:
            n, k = self._counts(key)
            se, sp = self._se, self._sp
            return np.array([k / se - (n - k) / (1 - se), k / (1 - sp) - (n - k) / sp])
        m1, m0, sd = self._belief.score_model
        s = np.array([score(p) for p in self._decodings.get(key, [])])
        return np.array([np.sum(s - m1), np.sum(m0 - s)]) / sd**2

    def _complete_information(self, key: tuple[int, int], r: float) -> np.ndarray:
        n, k = self._counts(key)
        if self._belief.score_model is None:
            se, sp = self._se, self._sp
            return np.array(
                [r * (k / se**2 + (n - k) / (1 - se) ** 2),
                 (1 - r) * ((n - k) / sp**2 + k / (1 - sp) ** 2)]
            )  # fmt: skip
        sd = self._belief.score_model[2]
        return np.array([r * n, (1 - r) * n]) / sd**2

    def _class_score(self, key: tuple[int, int]) -> np.ndarray:
        """Difference of the pair's complete-data scores between its two labels (per rate
        parameter): the missing information of an uncertain label is r (1 − r) times its
        square."""
        if self._belief.score_model is None:
            n, k = self._counts(key)
            se, sp = self._se, self._sp
            return np.array([k / se - (n - k) / (1 - se), (n - k) / sp - k / (1 - sp)])
        m1, m0, sd = self._belief.score_model
        s = np.array([score(p) for p in self._decodings.get(key, [])])
        return np.array([np.sum(s - m1), np.sum(s - m0)]) / sd**2

    def _new_information(self, r: float) -> np.ndarray:
        if self._belief.score_model is None:
            se, sp = self._se, self._sp
            return np.array([r**2 / (se * (1 - se)), (1 - r) ** 2 / (sp * (1 - sp))])
        sd = self._belief.score_model[2]
        return np.array([r**2, (1 - r) ** 2]) / sd**2

    # --- the criterion --------------------------------------------------------------------
    def _own(self, key: tuple[int, int]) -> float:
        """Mutual information of one decoding with the pair's own label (nats)."""
        b = self._belief
        p = float(self._posterior[key])
        if b.score_model is None:
            se, sp = self._se, self._sp
            q = p * se + (1 - p) * (1 - sp)
            return max(0.0, _h(q) - p * _h(se) - (1 - p) * _h(sp))
        # Scores: the hard decision at the model's threshold is a lower bound.
        se, sp = _clip(b.sensitivity), _clip(b.specificity)
        q = p * se + (1 - p) * (1 - sp)
        return max(0.0, _h(q) - p * _h(se) - (1 - p) * _h(sp))

    def through_rates(self, state: int, action: int) -> float:
        """Expected information (nats) about the path's labels that one decoding of a pair
        carries through the rate estimate."""
        r = float(self._label[state, action])
        after = 1.0 / (1.0 / self.var + self._new_information(r))
        return float(self._sensitivity_of_path @ (self.var - after))

    def value(self, state: int, action: int) -> float:
        """Expected information (nats) of one decoding of a pair whose label is wanted:
        about its own label and, through the rates, about the path's."""
        return self._own((state, action)) + self.through_rates(state, action)

    def worth_showing(
        self,
        piece: Sequence[tuple[int, int]],
        candidates: Iterable[tuple[str, tuple[int, int]]],
    ) -> tuple[str, tuple[int, int]] | None:
        """The candidate ``(where, pair)`` of most information, if it carries more than the
        mean information per move of ``piece``'s own moves (``None`` otherwise).

        The piece's pairs are shown for their own labels (:mod:`agent.online` chose them)
        and count both kinds of information; a probe's own label is wanted by nothing, so
        it counts only what it tells through the rates.
        """
        if not piece:
            return None
        bar = sum(self.value(*p) for p in piece) / len(piece)
        best, best_value = None, bar
        for where, pair in candidates:
            v = self.through_rates(*pair)
            if v > best_value:
                best, best_value = (where, pair), v
        return best


def probe_candidates(
    next_state: np.ndarray,
    piece: list[tuple[int, int]],
    excluded: frozenset | set,
    final_action: int,
) -> list[tuple[str, tuple[int, int]]]:
    """Moves that keep ``piece`` one contiguous rollout: ``("before", (s, a))`` with
    ``next_state[s, a]`` the piece's first cell, ``("after", (s, a))`` from the cell its
    last move reaches (not after ``final``). Moves that stay where they are, ``final`` and
    ``excluded`` pairs (the demonstration, the expert path, the piece) are left out."""
    out: list[tuple[str, tuple[int, int]]] = []
    if not piece:
        return out
    n_actions = next_state.shape[1]
    first = piece[0][0]
    for s, a in zip(*np.nonzero(next_state == first), strict=True):
        s, a = int(s), int(a)
        if s != first and a != final_action and (s, a) not in excluded:
            out.append(("before", (s, a)))
    last_s, last_a = piece[-1]
    if last_a != final_action:
        end = int(next_state[last_s, last_a])
        for a in range(n_actions):
            if a != final_action and int(next_state[end, a]) != end and (end, a) not in excluded:
                out.append(("after", (end, a)))
    return out
