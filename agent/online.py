"""Online IRL a person can sit through: evidence memory, active re-tests, stop rules.

Each iteration the learner plans the greedy policy for its current weights (value iteration
on the known grid, with the evidence memory's ErrP feature table), and decides what the
person has to *watch* to learn something:

1. the first iteration shows the expert path (the demonstration, see :mod:`agent.expert`):
   its ErrPs are measured, not assumed;
2. otherwise the greedy path's **doubtful** pairs — posterior between ``accept`` and
   ``reject`` of the :class:`~agent.evidence.EvidenceMemory` (never-decoded pairs are at the
   prior, so doubtful) — and expert pairs not yet confidently correct;
3. if the greedy path holds none, the expert path's pairs not yet confidently correct
   (a **re-test**: what the current weights would not show, but the stop rule needs);
4. if nothing is left to learn, nothing is shown: the iteration is evaluated on what the
   memory already knows (a *free* iteration; it costs the person nothing).

A watched piece may be extended by one **rate probe**, a move off the demonstration into
its first cell or out of its last, when the decoding is expected to tell more about the
labels of the expert path — through the estimate of the decoder's rates — than the piece's
own moves do on average (:mod:`agent.rate_probes`; ``rate_probes=True``, off by default).

Pairs already confidently correct are never re-shown. **Rollout start rule**: the watched
moves are one contiguous piece of the path, from the first pair to show through the run of
pairs to show that follows it (``gap`` known pairs inside a run are tolerated, default 0),
cut at the first pair a looping policy repeats and at ``max_rollout_moves``; the display
places the agent on the piece's first cell (``start_state``) — a placement, not a move, not
decoded — and the piece ends where it ends. The rest of the path is evaluated from memory.

μ(π) of the iteration is the greedy policy's exact discounted feature sum (a policy that
loops: its loop as a geometric series), its ErrP entries the memory's feature values after
the watched moves were decoded; the projection (or max-margin) step follows. The expert's
μ_E has ErrP 0: the person intends an error-free path.

Stop rules (``stop_reason``):

* ``converged`` — t ≤ ε **and** the greedy path is the expert path **and** every pair of it
  is confidently correct (posterior P(error) < ``accept``; a pair taken against the
  demonstration must reach that under the expert search's ``other_prior`` too);
* ``stalled`` — greedy path and t unchanged for ``stall_iterations`` iterations (an
  iteration that still watched moves on the path counts a fifth: that evidence may yet tip
  the policy), or 5 × ``stall_iterations`` free iterations in a row (the IRL only re-plans
  on what it knows): first a re-test of that path's pairs off the expert path (else of the
  expert's undecided pairs), up to ``max_retests`` times; no change after that, it stops;
* ``budget`` — ``watched_budget`` watched moves (a session can derive it from minutes);
* ``iterations`` — ``max_iterations`` evaluated policies (free ones included);
* ``chance`` — the session's own estimate of the decoder (:mod:`agent.evidence`) says it
  carries no evidence, after enough decodings (:attr:`EvidenceMemory.at_chance`).

Every iteration re-estimates the decoder's sensitivity and specificity jointly with the
pair posteriors (MAP-EM, seeded by the belief the learner was given, with the
demonstration as the label prior); :attr:`IterationResult.sensitivity` and ``.specificity``
report the estimate after that iteration. The label prior is pooled by default: the share
of demonstrated pairs the person sees as errors is estimated with the rates, and a
demonstrated pair's posterior starts from it (:mod:`agent.evidence`, "The pooled label
prior"); :attr:`IterationResult.demo_error_share` reports it.

Typical use by a closed-loop session::

    irl = OnlineIRL(world, [demo], belief=belief, rng=np.random.default_rng(seed))
    while not irl.done:
        moves = irl.plan_rollout()          # place the agent on irl.start_state first
        for state, action in moves:
            ...show the move, send its marker, wait for its decoded P(error)...
            irl.observe(state, action, p_error)      # p_error may be None
        result = irl.end_iteration()                  # IterationResult for the GUI
    irl.stop_reason, irl.pair_report()

:func:`run_online` does the same with any :class:`~agent.errp_source.ErrPSource`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import Demonstration
from agent.errors import AgentInputError
from agent.errp_source import ErrPSource
from agent.evidence import EvidenceMemory, logit
from agent.expert import most_plausible_path, pair_costs
from agent.gridworld import ACTIONS, FINAL, GridWorld
from agent.irl import IRLLoop, IterationResult, drive, make_updater, normalized
from agent.planning import Solver
from agent.rate_probes import RateInformation, probe_candidates
from agent.settings import DEFAULTS, IRLSettings, StopReason
from agent.value_iteration import ValueIterationSolver

__all__ = [
    "STOP_REASONS",
    "EvidenceMemory",
    "IterationResult",
    "OnlineIRL",
    "OnlineRunResult",
    "rollout_cap",
    "run_online",
]

STOP_REASONS = tuple(StopReason)

#: Belief used when none is given: a typical single-trial ErrP decoder (70–90 % in the
#: literature); a session takes it from the model file's operating point instead.
DEFAULT_BELIEF = DecoderBelief(sensitivity=0.8, specificity=0.8)

#: Hyper-prior mean of the share of demonstrated pairs the person sees as errors (the pooled
#: label prior, :meth:`agent.evidence.EvidenceMemory.set_shares`). Its strength is the number
#: of demonstrated pairs, so the share of a demonstration whose pairs all decode as correct
#: ends near half of it: 0.1, the expert-path search's ``demo_prior`` — the learner then
#: trusts a clean demonstration as much as its path search does, never more, and no
#: demonstrated pair is accepted (posterior < 0.05) on the pooled prior alone.
DEMO_SHARE = 0.2

#: Free iterations in a row (× ``stall_iterations``) that count as a stall.
FREE_STALL_FACTOR = 5

#: Moves a planned rollout may take beyond the longest demonstration.
ROLLOUT_SLACK = 5


def rollout_cap(demonstrations: Demonstration | Sequence[Demonstration]) -> int:
    """Moves per planned rollout at most: the longest demonstration's pairs + 5.

    The one rule for the simulator and the session: every shown move costs the person
    about 1.5 s, and a policy that wanders far beyond the demonstration's length teaches
    little more than its first steps.
    """
    demos = [demonstrations] if isinstance(demonstrations, Demonstration) else demonstrations
    return max(len(d.pairs) for d in demos) + ROLLOUT_SLACK


class OnlineIRL(IRLLoop):
    """Online apprenticeship learning that chooses what the person watches.

    Parameters
    ----------
    world : GridWorld
    demonstrations : Demonstration or sequence of Demonstration
    belief : DecoderBelief, optional
        What the agent believes about its decoder (default :data:`DEFAULT_BELIEF`); ignored
        when ``memory`` is given.
    memory : EvidenceMemory, optional
        Where decodings go (default: a new one with ``belief`` and ``prior``).
    prior : float
        P(error) of a never-decoded pair.
    demo_prior, other_prior : float
        P(error) the expert-path search assumes, before evidence, for a demonstrated pair
        and for any other pair (:mod:`agent.expert`).
    label_prior_other : float
        P(error) of a pair off the demonstration in the decoder's rate estimate (a
        demonstrated pair: ``demo_prior``); used when the learner builds its own memory
        (with ``pooled_prior``: the hyper-prior mean of the others' share).
    pooled_prior : bool
        Pool the label prior (:meth:`agent.evidence.EvidenceMemory.set_shares`): the shares
        of demonstrated and other pairs seen as errors are estimated in the session, and the
        demonstrated pairs' posteriors start from theirs (default; ``False``: from
        ``prior``). Used when the learner builds its own memory.
    demo_share : float
        Hyper-prior mean of the demonstrated pairs' share (:data:`DEMO_SHARE`).
    gamma, epsilon : float
    max_iterations : int
        Evaluated policies at most (free iterations included).
    max_rollout_moves : int, optional
        Moves shown in one iteration at most; default :func:`rollout_cap`.
    watched_budget : int
        Watched moves at most.
    stall_iterations : int
        K of the stall detector.
    max_retests : int
        Re-test rounds a stall may trigger before the run stops as ``stalled``.
    gap : int
        Known pairs allowed inside one watched piece (see the rollout start rule).
    off_expert_moves : int
        A policy piece ends after this many pairs off the expert path (0: no cut; see
        :meth:`_cut_off_expert`).
    rate_probes : bool
        Extend a watched piece by one move off the demonstration when its decoding is
        expected to tell more, through the rate estimate, than the piece's own moves
        (:mod:`agent.rate_probes`; off by default: see ``docs/agent.md``).
    algorithm : {"projection", "max-margin"}
    rng : numpy.random.Generator
    fmap : FeatureMap or StateActionFeatures, optional
        Features of another world or feature set (default: the report's on ``world``).
    solver : inner solver, optional
        A model-based inner solver (default :class:`~agent.value_iteration.ValueIterationSolver`).

    Attributes
    ----------
    stop_reason : str or None
        One of :data:`STOP_REASONS` once done.
    expert : list of (int, int)
        The expert path aimed for.
    start_state : int or None
        Where the display places the agent before the current watched moves.
    path : list of (int, int)
        The current greedy path from the start, up to ``final`` or its first repeated cell.
    """

    @classmethod
    def from_settings(
        cls,
        world: GridWorld,
        demonstrations: Demonstration | Sequence[Demonstration],
        settings: IRLSettings,
        **kwargs: Any,
    ) -> OnlineIRL:
        """The learner an :class:`agent.settings.IRLSettings` describes (``kwargs``: the
        other parameters, ``rng`` and ``belief`` among them)."""
        return cls(
            world,
            demonstrations,
            prior=settings.prior,
            gamma=settings.gamma,
            epsilon=settings.epsilon,
            max_iterations=settings.max_iterations,
            max_rollout_moves=settings.max_rollout_moves,
            watched_budget=settings.watched_budget,
            algorithm=settings.algorithm,
            rate_probes=settings.rate_probes,
            **kwargs,
        )

    def __init__(
        self,
        world: GridWorld,
        demonstrations: Demonstration | Sequence[Demonstration],
        *,
        belief: DecoderBelief | None = None,
        memory: EvidenceMemory | None = None,
        prior: float = DEFAULTS.prior,
        demo_prior: float = 0.1,
        other_prior: float = 0.99,
        label_prior_other: float = 0.9,
        pooled_prior: bool = True,
        demo_share: float = DEMO_SHARE,
        gamma: float = DEFAULTS.gamma,
        epsilon: float = DEFAULTS.epsilon,
        max_iterations: int = DEFAULTS.max_iterations,
        max_rollout_moves: int | None = DEFAULTS.max_rollout_moves,
        watched_budget: int = DEFAULTS.watched_budget,
        stall_iterations: int = 10,
        max_retests: int = 3,
        gap: int = 0,
        off_expert_moves: int = 1,
        rate_probes: bool = DEFAULTS.rate_probes,
        algorithm: str = DEFAULTS.algorithm,
        rng: np.random.Generator,
        fmap: Any = None,
        solver: Solver | None = None,
    ) -> None:
        if solver is not None and solver.model_free:
            raise AgentInputError(
                "the online learner plans on the known model: use a model-based solver "
                "(value-iteration, fitted-q, lspi, mlp-q)"
            )
        demos = (
            (demonstrations,)
            if isinstance(demonstrations, Demonstration)
            else tuple(demonstrations)
        )
        if not demos:
            raise AgentInputError("the online learner needs at least one demonstration")
        demo_pairs = frozenset(p for d in demos for p in d.pairs)
        if memory is None:
            if not 0.0 < label_prior_other < 1.0:
                raise AgentInputError(f"label_prior_other {label_prior_other} is not in (0, 1)")
            label_prior = np.full((world.n_states, world.n_actions), float(label_prior_other))
            for s, a in demo_pairs:
                label_prior[s, a] = demo_prior
            memory = EvidenceMemory(
                world.n_states,
                world.n_actions,
                belief or DEFAULT_BELIEF,
                prior=prior,
                label_prior=label_prior,
            )
            if pooled_prior:
                mask = np.zeros(label_prior.shape, dtype=bool)
                for s, a in demo_pairs:
                    mask[s, a] = True
                memory.set_shares(mask, (demo_share, label_prior_other))
        if not isinstance(memory, EvidenceMemory):
            raise AgentInputError("OnlineIRL needs an EvidenceMemory (posteriors per pair)")
        if (
            watched_budget < 1
            or stall_iterations < 1
            or min(max_retests, gap, off_expert_moves) < 0
        ):
            raise AgentInputError(
                "watched_budget and stall_iterations must be at least 1, max_retests, gap "
                "and off_expert_moves non-negative"
            )
        if not 0.0 < demo_prior < other_prior < 1.0:
            raise AgentInputError(
                f"expert-path priors must satisfy 0 < demo_prior ({demo_prior}) < "
                f"other_prior ({other_prior}) < 1"
            )
        self.memory = memory
        self.demo_prior = float(demo_prior)
        self.other_prior = float(other_prior)
        self._accept_log_odds = logit(memory.accept)
        self._override_shift = max(0.0, logit(other_prior) - logit(memory.prior))
        self.watched_budget = int(watched_budget)
        self.stall_iterations = int(stall_iterations)
        self.max_retests = int(max_retests)
        self.gap = int(gap)
        self.off_expert_moves = int(off_expert_moves)
        self.rate_probes = bool(rate_probes)
        self.probes = 0
        self.stop_reason: str | None = None
        self.expert_changes = 0
        self.retests = 0
        self.start_state: int | None = None
        self._demo_pairs = demo_pairs
        self._segment: list[tuple[int, int]] | None = None
        self._segment_kind = "free"
        self._watched_before = 0
        self._show_expert_first = True
        self._retest_pending = False
        self._stall = 0.0
        self._free_streak = 0
        self._retest_rounds = 0
        self._last_key: tuple | None = None
        super().__init__(
            world,
            demos,
            rng=rng,
            use_errp=True,
            errp_feature=memory,
            solver=solver if solver is not None else ValueIterationSolver(),
            algorithm=algorithm,
            fmap=fmap,
            gamma=gamma,
            epsilon=epsilon,
            max_iterations=max_iterations,
            max_rollout_moves=max_rollout_moves or rollout_cap(demos),
        )
        self.expert: list[tuple[int, int]] = []
        self._expert_set: frozenset = frozenset()
        self._update_expert()
        self.expert_changes = 0
        self.path = self._path_and_loop()[0]

    # --- state ----------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        """Whether a stop rule has fired (see :data:`STOP_REASONS`)."""
        return self.stop_reason is not None

    @property
    def final_path(self) -> list[tuple[int, int]]:
        """The greedy path of the policy in use (:attr:`path`, not re-planned after a stop).

        After a stop in an evaluation (converged, chance, iterations, stalled) it is the last
        evaluated path; after a ``budget`` stop, that of the policy planned after it.
        """
        return list(self.path)

    @property
    def belief(self) -> DecoderBelief:
        """The decoder's rates in use: the session's latest estimate (see :mod:`agent.evidence`)."""
        return self.memory.effective_belief

    def _stop(self, reason: str) -> None:
        self.stop_reason = reason

    def _update_expert(self) -> None:
        mem = self.memory
        costs = pair_costs(
            mem.decoded_log_odds(), 0.5, self._demo_pairs, self.demo_prior, self.other_prior
        )
        expert = most_plausible_path(self.world, costs)
        if expert != self.expert:
            self.expert = expert
            self._expert_set = frozenset(expert)
            self.expert_changes += 1
            # The person intends an error-free path: μ_E's ErrP entry is 0. A new target
            # restarts the projection: μ̄ was built to approach the old one.
            self.mu_expert = self.fmap.expectations(expert, np.zeros(len(expert)), self.gamma)
            self.updater = make_updater(self.algorithm, self.mu_expert)

    # --- what to show ---------------------------------------------------------------------
    def is_confident(self, state: int, action: int) -> bool:
        """Whether a pair is confidently correct (stop rule; never re-shown).

        A demonstrated pair needs posterior < ``accept`` (memory prior); a pair the expert
        path takes *against* the demonstration needs it under ``other_prior`` too: the
        agent overrides what the person showed only on strong evidence.
        """
        mem = self.memory
        lo = mem.log_odds_of(state, action)
        if (state, action) not in self._demo_pairs:
            lo += self._override_shift
        return lo < self._accept_log_odds

    def _needs_showing(self, state: int, action: int) -> bool:
        if (state, action) in self._expert_set:
            return not self.is_confident(state, action)
        return self.memory.is_doubtful(state, action)

    def _piece(self, path: list[tuple[int, int]], marks: list[int]) -> list[tuple[int, int]]:
        """The contiguous piece of ``path`` from its first marked index (gap rule)."""
        if not marks:
            return []
        end = marks[0]
        for i in marks[1:]:
            if i - end > self.gap + 1:
                break
            end = i
        piece = path[marks[0] : end + 1]
        # A greedy policy that loops repeats its pairs until the cap: one showing each.
        seen: set[tuple[int, int]] = set()
        for k, pair in enumerate(piece):
            if pair in seen:
                return piece[:k]
            seen.add(pair)
        return piece

    def _cut_off_expert(self, piece: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """A policy piece ends after its ``off_expert_moves``-th pair off the expert path.

        Expected information per watched move: once the first pair off the expert path is
        decoded, the greedy path beyond it is likely to change (that pair is most likely an
        error), so decodings of the pairs after it are worth little in expectation.
        """
        if self.off_expert_moves == 0:
            return piece
        seen = 0
        for k, pair in enumerate(piece):
            if pair not in self._expert_set:
                seen += 1
                if seen >= self.off_expert_moves:
                    return piece[: k + 1]
        return piece

    def _with_probe(self, piece: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """``piece`` with the probe worth its move before or after it, if any
        (:mod:`agent.rate_probes`)."""
        info = RateInformation(self.memory, self.expert)
        excluded = self._demo_pairs | self._expert_set | set(piece)
        candidates = probe_candidates(self.world.next_state, piece, excluded, FINAL)
        choice = info.worth_showing(piece, candidates)
        if choice is None:
            return piece
        self.probes += 1
        where, pair = choice
        return [pair, *piece] if where == "before" else [*piece, pair]

    def _choose(self) -> tuple[list[tuple[int, int]], str]:
        expert_marks = [i for i, (s, a) in enumerate(self.expert) if not self.is_confident(s, a)]
        if self._show_expert_first:
            self._show_expert_first = False
            if expert_marks:
                return self._piece(self.expert, expert_marks), "expert"
        if self._retest_pending:
            self._retest_pending = False
            off = [i for i, p in enumerate(self.path) if p not in self._expert_set]
            if off:
                return self._piece(self.path, off), "retest"
            if expert_marks:
                return self._piece(self.expert, expert_marks), "retest"
        marks = [i for i, (s, a) in enumerate(self.path) if self._needs_showing(s, a)]
        if marks:
            return self._cut_off_expert(self._piece(self.path, marks)), "policy"
        if expert_marks:
            return self._piece(self.expert, expert_marks), "expert"
        return [], "free"

    # --- the step-wise API ----------------------------------------------------------------
    def plan_rollout(self) -> list[tuple[int, int]]:
        """The moves the person watches this iteration (``[]`` once done).

        Iterations with nothing to show are evaluated on the spot (free); the agent is
        placed on :attr:`start_state` before the first returned move. Calling it again in
        the same iteration returns the same moves.
        """
        if self._segment is not None:
            return list(self._segment)
        while not self.done:
            remaining = self.watched_budget - self.watched_moves
            if remaining <= 0:
                self._stop("budget")
                break
            piece, kind = self._choose()
            if piece:
                cap = min(remaining, self.max_rollout_moves)
                piece = piece[:cap]
                if self.rate_probes and len(piece) < cap:
                    piece = self._with_probe(piece)
                self._segment = piece
                self._segment_kind = kind
                self._watched_before = self.watched_moves
                self.start_state = self._segment[0][0]
                return list(self._segment)
            self._segment_kind = "free"
            self._watched_before = self.watched_moves
            self.start_state = None
            self._evaluate()
        return []

    def reset_evidence(
        self, belief: DecoderBelief, decodings: dict[tuple[int, int], list[float]]
    ) -> None:
        """The decoder changed (a refit in the session): its belief and every pair's
        decodings as the new decoder gives them replace the memory's
        (:meth:`agent.evidence.EvidenceMemory.replace_decodings`); the expert path follows."""
        self.memory.replace_decodings(belief, decodings)
        self._update_expert()

    def observe(self, state: int, action: int, p_error: float | None) -> None:
        """Record the decoded P(error) of a watched move (``None`` or NaN: undecodable)."""
        if p_error is not None and math.isnan(p_error):
            p_error = None  # the ErrP stream marks undecodable moves with NaN
        self.watched_moves += 1
        self.env_steps += 1
        if p_error is None:
            self.undecoded_moves += 1
        self.memory.observe(state, action, p_error)

    def end_iteration(self) -> IterationResult:
        """Close the watched moves: update the evidence, the IRL step, the stop rules."""
        if self._segment is None:
            self.plan_rollout()
        if self._segment is None:  # finished while evaluating free iterations
            if not self.results:
                raise RuntimeError("the online learner stopped before its first iteration")
            return self.results[-1]
        return self._evaluate()

    def _evaluate(self) -> IterationResult:
        mem = self.memory
        mem.refresh_belief()
        self._update_expert()
        moves = self.path
        t, w_next = self.updater.add(self._policy_expectations())
        on_expert = moves == self.expert
        self.converged = (
            t <= self.epsilon and on_expert and all(self.is_confident(s, a) for s, a in moves)
        )
        watched = self.watched_moves - self._watched_before
        result = self._record(moves, t, watched, watched, self._segment_kind, self.start_state)
        result.sensitivity = mem.effective_belief.sensitivity
        result.specificity = mem.effective_belief.specificity
        if mem.shares is not None:
            result.demo_error_share = mem.shares[0]
        self._segment = None
        if self.converged:
            self._stop("converged")
        elif mem.at_chance:
            self._stop("chance")
        elif self.iteration >= self.max_iterations:
            self._stop("iterations")
        else:
            self._check_stall(moves, t, watched)
        if not self.done:
            # t = 0 with the stop rule unmet (an expert pair not yet confident): w would be
            # 0 and every action tie; keep planning with the weights that got there.
            if float(np.linalg.norm(w_next)) > 1e-12:
                self.weights = normalized(w_next)
            self._plan()
            self.path = self._path_and_loop()[0]
        return result

    def _policy_expectations(self) -> np.ndarray:
        """μ(π) of the greedy policy, exactly: its path from the start, and if the policy
        loops instead of taking ``final``, the loop repeated forever (a geometric series).

        A cut-off rollout would disagree with the values value iteration planned on, and
        the projection could then stall on a looping policy it keeps preferring.
        """
        mem = self.memory
        path, loop_start = self._path_and_loop()
        values = np.array([mem.value(s, a) for s, a in path])
        g = self.gamma
        mu = self.fmap.expectations(path[:loop_start], values[:loop_start], g)
        if loop_start < len(path):
            cycle = self.fmap.expectations(path[loop_start:], values[loop_start:], g)
            mu = mu + g**loop_start / (1.0 - g ** (len(path) - loop_start)) * cycle
        return mu

    def _path_and_loop(self) -> tuple[list[tuple[int, int]], int]:
        """The greedy path up to ``final`` or its first repeated cell, and where its loop
        starts (``len(path)`` when it ends with ``final``)."""
        first: dict[int, int] = {}
        path: list[tuple[int, int]] = []
        s = self.world.start_state
        while s not in first:
            first[s] = len(path)
            a = int(self.policy[s])
            path.append((s, a))
            if a == FINAL:
                return path, len(path)
            s = int(self.world.next_state[s, a])
        return path, first[s]

    def _check_stall(self, moves: list[tuple[int, int]], t: float, watched: int) -> None:
        """Stall detector: same greedy path and same t for K iterations.

        Iterations that watched nothing count fully (nothing can change any more); those
        still gathering evidence on the path count a fifth (it may yet tip the policy).
        """
        key = tuple(moves)
        same = (
            self._last_key is not None
            and key == self._last_key[0]
            and abs(t - self._last_key[1]) <= 1e-9 * max(1.0, t)
        )
        self._last_key = (key, t)
        self._free_streak = self._free_streak + 1 if watched == 0 else 0
        if same:
            self._stall += 1.0 if watched == 0 else 0.2
        elif self._segment_kind in ("policy", "expert"):
            # Progress: a new policy, and it still had something to learn from the person.
            self._stall = 0.0
            self._retest_rounds = 0
        # Policies that keep changing on what the memory already knows, with nothing left
        # to show, are a stall too: the IRL only re-plans (5 K such iterations in a row).
        wandering = self._free_streak >= FREE_STALL_FACTOR * self.stall_iterations
        if self._stall < self.stall_iterations and not wandering:
            return
        self._stall = 0.0
        self._free_streak = 0
        if self._retest_rounds < self.max_retests:
            self._retest_rounds += 1
            self.retests += 1
            self._retest_pending = True
        else:
            self._stop("stalled")

    # --- reports --------------------------------------------------------------------------
    def belief_report(self) -> dict:
        """What the learner was told about its decoder and its estimate after each iteration.

        ``{"told": {sensitivity, specificity, n_error, n_correct}, "estimates": [{iteration,
        watched (so far), sensitivity, specificity[, demo_error_share]}, ...]}``
        (``demo_error_share``: the pooled label prior's share of demonstrated pairs seen as
        errors, see :meth:`agent.evidence.EvidenceMemory.set_shares`).
        """
        told = self.memory.belief
        estimates, watched = [], 0
        for r in self.results:
            watched += r.watched
            if r.sensitivity is not None:
                row = {
                    "iteration": r.iteration,
                    "watched": watched,
                    "sensitivity": round(r.sensitivity, 4),
                    "specificity": round(r.specificity, 4),
                }
                if r.demo_error_share is not None:
                    row["demo_error_share"] = round(r.demo_error_share, 4)
                estimates.append(row)
        return {
            "told": {
                "sensitivity": told.sensitivity,
                "specificity": told.specificity,
                "n_error": told.n_error,
                "n_correct": told.n_correct,
            },
            "estimates": estimates,
        }

    def pair_report(self) -> list[dict]:
        """Every decoded pair: cell, action, decodings, alarms, posterior P(error)."""
        mem = self.memory
        out = []
        for s, a in zip(*np.nonzero(mem.counts), strict=True):
            x, y = self.world.coords(int(s))
            out.append(
                {
                    "x": x,
                    "y": y,
                    "action": ACTIONS[int(a)],
                    "decodings": int(mem.counts[s, a]),
                    "alarms": int(mem.alarms[s, a]),
                    "posterior": round(mem.posterior_of(int(s), int(a)), 6),
                    "on_expert_path": (int(s), int(a)) in self._expert_set,
                }
            )
        return out


@dataclass
class OnlineRunResult:
    """Outcome of :func:`run_online`.

    Attributes
    ----------
    converged : bool
        The stop rule ``converged`` fired.
    stop_reason : str
    iterations : int
    watched_moves : int
        Moves shown and decoded (the person's cost).
    undecoded_moves : int
    t_history : list of float
    weights : ndarray
        Unit-norm weights of the last planned policy.
    reproduces_demo : bool
        Whether the last greedy path is exactly a demonstrated trajectory.
    final_path : list of (int, int)
        The last greedy path.
    expert : list of (int, int)
        The expert path the learner aimed for at the end.
    belief : DecoderBelief
        The belief in use at the end.
    iteration_results : list of IterationResult
    """

    converged: bool
    stop_reason: str
    iterations: int
    watched_moves: int
    undecoded_moves: int
    t_history: list[float]
    weights: np.ndarray
    reproduces_demo: bool
    final_path: list[tuple[int, int]]
    expert: list[tuple[int, int]]
    belief: DecoderBelief
    iteration_results: list[IterationResult] = field(default_factory=list)


def run_online(
    irl: OnlineIRL, source: ErrPSource, world: GridWorld | None = None
) -> OnlineRunResult:
    """Drive ``irl`` to a stop rule, decoding every watched move with ``source``."""
    if world is not None and world != irl.world:
        raise ValueError("world differs from the world the OnlineIRL was built on")
    record = drive(irl, source)
    last = irl.results[-1]
    return OnlineRunResult(
        converged=irl.converged,
        stop_reason=str(irl.stop_reason),
        iterations=record.iterations,
        watched_moves=record.watched_moves,
        undecoded_moves=record.undecoded_moves,
        t_history=record.t_history,
        weights=last.weights,
        reproduces_demo=last.reproduces_demo,
        final_path=list(irl.path),  # not re-planned after a stop: the last evaluated one
        expert=list(irl.expert),
        belief=irl.belief,
        iteration_results=list(irl.results),
    )
