"""What the session shows next: scripted calibration moves or the online IRL agent's rollouts.

A planner hands the session one rollout (a list of ``(state, action)`` pairs) at a time,
is told every decoded P(error), and closes each rollout with :meth:`end_iteration`. The
session core never knows which kind it drives.
"""

from __future__ import annotations

from dataclasses import asdict, is_dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from agent.gridworld import ACTIONS, DELTAS, FINAL, GridWorld
from agent.settings import StopReason
from app.session.state import IRL_ENDINGS, Ending

if TYPE_CHECKING:
    from agent.online import OnlineIRL

#: What a planner without a learner reports (the keys every summary carries).
NO_LEARNER: dict[str, Any] = {
    "irl_stop_reason": None,
    "irl_watched_moves": None,
    "irl_probes": None,
    "irl_belief": None,
    "irl_belief_told": None,
    "irl_belief_estimates": [],
    "irl_pairs": [],
}

class Planner(Protocol):
    """Source of the moves a session executes; every member is required (the core never
    probes for one)."""

    def next_rollout(self) -> list[tuple[int, int]] | None:
        """The next rollout's ``(state, action)`` pairs, or ``None`` when the session is done."""
        ...

    def observe(self, state: int, action: int, p_error: float | None) -> None:
        """A decoded P(error) (``None``: undecodable) for an executed move."""
        ...

    def end_iteration(self) -> dict[str, Any] | None:
        """Close the current rollout; return an iteration record to log (or ``None``)."""
        ...

    def iterations_without_moves(self) -> list[dict[str, Any]]:
        """Records of the iterations the learner closed while choosing the next rollout,
        with nothing to show (its evidence already decided them), since the last call;
        the core logs them as iterations before the next rollout."""
        ...

    @property
    def converged(self) -> bool:
        """Whether the learner has converged (always ``False`` for scripted moves)."""
        ...

    @property
    def stop_reason(self) -> Ending | None:
        """How the session ends once :meth:`next_rollout` says ``None``."""
        ...

    @property
    def start_state(self) -> int | None:
        """Cell the display places the agent on before the next rollout (``None``: where the
        last move left it)."""
        ...

    def scripted_error(self, state: int, action: int) -> bool | None:
        """Whether a move is a scripted error (``None``: moves are not scripted)."""
        ...

    def posteriors(self) -> dict[tuple[int, int, int], float]:
        """Posterior P(error) per visited ``(x, y, action)``, for the display."""
        ...

    def report(self) -> dict[str, Any]:
        """The planner's figures for ``summary.json`` (the same keys from every planner)."""
        ...


class CalibrationPlanner:
    """Scripted moves along the demonstrated trajectory with a set number of erroneous moves.

    Each rollout walks the demonstration from the start. Before ``n_errors`` of the block's
    demonstrated steps, drawn at random without replacement, a wrong move is inserted
    (another direction that actually moves the agent); the agent is then put back on the
    demonstrated cell, so the next move continues the trajectory and exactly the scripted
    moves are errors under the trajectory ErrP model. The block has exactly ``n_moves``
    moves, ``n_errors`` of them errors: a decoder is calibrated on a known number of error
    epochs, not on a draw.

    Parameters
    ----------
    world : GridWorld
        The gridworld.
    demonstration : list of (state, action)
        The demonstrated pairs, ending with ``final`` at the goal.
    n_moves : int
        Total number of moves of the block.
    n_errors : int
        Erroneous moves among them, ``0 <= n_errors <= n_moves // 2`` (every wrong move is
        followed by a demonstrated one).
    rng : numpy.random.Generator
        Randomness of the script.
    """

    def __init__(
        self,
        world: GridWorld,
        demonstration: list[tuple[int, int]],
        n_moves: int,
        n_errors: int,
        rng: np.random.Generator,
    ) -> None:
        if not 0 <= n_errors <= n_moves // 2:
            raise ValueError(
                f"n_errors must be between 0 and n_moves // 2 = {n_moves // 2}, got {n_errors}"
            )
        self.world = world
        self.demonstration = list(demonstration)
        self.n_moves = int(n_moves)
        self.n_errors = int(n_errors)
        self.rng = rng
        self.planned = 0
        self._steps = 0  # demonstrated steps planned so far
        n_steps = self.n_moves - self.n_errors
        self._wrong_before = frozenset(
            int(i) for i in rng.choice(n_steps, size=self.n_errors, replace=False)
        )
        self._iteration = 0

    @property
    def converged(self) -> bool:
        return False

    def _wrong_action(self, state: int, right: int) -> int:
        x, y = self.world.coords(state)
        options = [
            a
            for a, (dx, dy) in enumerate(DELTAS)
            if a not in (right, FINAL) and self.world.contains(x + dx, y + dy)
        ]
        return int(self.rng.choice(options))

    def next_rollout(self) -> list[tuple[int, int]] | None:
        if self.planned >= self.n_moves:
            return None
        rollout: list[tuple[int, int]] = []
        for state, action in self.demonstration:
            if self.planned >= self.n_moves:
                break
            if self._steps in self._wrong_before:
                rollout.append((state, self._wrong_action(state, action)))
                self.planned += 1
            rollout.append((state, action))
            self.planned += 1
            self._steps += 1
        self._iteration += 1
        return rollout

    @property
    def stop_reason(self) -> Ending | None:
        return Ending.CALIBRATION_DONE if self.planned >= self.n_moves else None

    @property
    def start_state(self) -> int | None:
        return None

    def scripted_error(self, state: int, action: int) -> bool | None:
        """Whether a move is an erroneous one of the script (not a demonstrated pair)."""
        return (state, action) not in set(self.demonstration)

    def posteriors(self) -> dict[tuple[int, int, int], float]:
        return {}

    def report(self) -> dict[str, Any]:
        return dict(NO_LEARNER)

    def observe(self, state: int, action: int, p_error: float | None) -> None:
        # Scripted moves do not depend on the decoder; the session logs every decision.
        return None

    def end_iteration(self) -> dict[str, Any] | None:
        return None

    def iterations_without_moves(self) -> list[dict[str, Any]]:
        return []


class OnlineIRLPlanner:
    """The online IRL agent (:class:`agent.online.OnlineIRL`) as a session planner.

    Parameters
    ----------
    irl : agent.online.OnlineIRL
        The online learner.
    max_iterations : int
        Stop after this many IRL iterations even when not converged.
    """

    def __init__(self, irl: OnlineIRL, max_iterations: int) -> None:
        self.irl = irl
        self.max_iterations = int(max_iterations)
        self.iterations = 0
        self.results: list[Any] = []
        self._taken = 0  # the learner's results handed to the core so far

    @property
    def converged(self) -> bool:
        return bool(self.irl.converged)

    @property
    def stop_reason(self) -> Ending | None:
        """Why the learner stopped, as a session ending (``None`` while it runs)."""
        reason = self.irl.stop_reason
        if reason is None:
            return Ending.NOT_CONVERGED if self.iterations >= self.max_iterations else None
        return IRL_ENDINGS[StopReason(reason)]

    @property
    def start_state(self) -> int | None:
        """Cell the display places the agent on before the next rollout (not a move)."""
        return self.irl.start_state

    def scripted_error(self, state: int, action: int) -> bool | None:
        return None

    def next_rollout(self) -> list[tuple[int, int]] | None:
        if self.converged or self.iterations >= self.max_iterations or self.irl.done:
            return None
        moves = [(int(s), int(a)) for s, a in self.irl.plan_rollout()]
        # An empty rollout: the learner stopped while evaluating what it already knew.
        return moves or None

    def posteriors(self) -> dict[tuple[int, int, int], float]:
        """Posterior P(error) per visited (x, y, action), for the display."""
        return {
            (r["x"], r["y"], ACTIONS.index(r["action"])): r["posterior"]
            for r in self.irl.pair_report()
        }

    def report(self) -> dict[str, Any]:
        """The learner's figures for ``summary.json``."""
        irl = self.irl
        beliefs = irl.belief_report()
        return {
            "irl_stop_reason": irl.stop_reason,
            "irl_watched_moves": irl.watched_moves,
            "irl_probes": irl.probes,  # moves shown for the decoder's rates (agent.rate_probes)
            "irl_belief": irl.belief.label,
            # What the agent was told about its decoder and its estimate per iteration.
            "irl_belief_told": beliefs["told"],
            "irl_belief_estimates": beliefs["estimates"],
            "irl_pairs": irl.pair_report(),
        }

    def observe(self, state: int, action: int, p_error: float | None) -> None:
        self.irl.observe(state, action, p_error)

    def end_iteration(self) -> dict[str, Any] | None:
        self.irl.end_iteration()
        new = self._new_results()
        return new[-1] if new else None

    def iterations_without_moves(self) -> list[dict[str, Any]]:
        return self._new_results()

    def _new_results(self) -> list[dict[str, Any]]:
        """The learner's iteration results not yet handed over, as JSON-ready records
        (``plan_rollout`` evaluates iterations with nothing to show on the spot)."""
        new = self.irl.results[self._taken:]
        self._taken = len(self.irl.results)
        self.iterations += len(new)
        self.results.extend(new)
        return [_json_record(r) for r in new]


def _json_record(result: Any) -> dict[str, Any]:
    record = asdict(result) if is_dataclass(result) else dict(vars(result))
    out: dict[str, Any] = {}
    for key, value in record.items():
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        out[key] = value
    return out
