"""The seed report's simulated ErrP oracles, with decoding noise.

Two ground truths (section 4.1.3 of the report):

* :class:`DistanceErrPModel` (plain RL): a move is an error when it does not bring the agent
  closer to the goal (Manhattan distance); ``final`` away from the goal is an error.
* :class:`TrajectoryErrPModel` (IRL): a move is an error when its (state, action) pair is not
  one of the demonstrated pairs, or when it follows a demonstration backwards.

Both simulate an imperfect decoder with a sensitivity P(report error | error) and a
specificity P(report correct | correct) (``accuracy`` sets both), and implement
:class:`agent.errp_source.ErrPSource`, so IRL code cannot tell them from the live decoder.
``is_error`` is the noise-free ground truth (the synthetic EEG subject uses it to decide
whether it "perceives" an error).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from agent.demonstrations import Demonstration
from agent.errors import AgentInputError
from agent.errp_source import Move
from agent.gridworld import ACTIONS, FINAL, GridWorld


@dataclass(frozen=True)
class DecoderSpec:
    """Simulated decoder quality.

    Attributes
    ----------
    sensitivity : float
        P(the decoder reports an error | the move was an error).
    specificity : float
        P(the decoder reports no error | the move was correct).
    """

    sensitivity: float = 1.0
    specificity: float = 1.0

    def __post_init__(self) -> None:
        for name in ("sensitivity", "specificity"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise AgentInputError(f"{name} {v} is not in [0, 1]")

    @property
    def is_symmetric(self) -> bool:
        """Whether sensitivity equals specificity (then it is the accuracy)."""
        return self.sensitivity == self.specificity

    @property
    def label(self) -> str:
        """``"0.9"`` for a symmetric decoder, ``"0.7/0.95"`` (sensitivity/specificity) else."""
        if self.is_symmetric:
            return f"{self.sensitivity:g}"
        return f"{self.sensitivity:g}/{self.specificity:g}"

    @classmethod
    def from_accuracy(cls, accuracy: float) -> DecoderSpec:
        """Symmetric decoder with the given accuracy."""
        return cls(sensitivity=float(accuracy), specificity=float(accuracy))


def parse_decoder(text: str) -> DecoderSpec | None:
    """Parse an ``--errp`` value: ``none``, an accuracy ``0.9`` or ``SENS/SPEC`` ``0.7/0.95``.

    Returns ``None`` for ``none`` (no ErrP feature at all).
    """
    t = text.strip().lower()
    if t == "none":
        return None
    try:
        parts = [float(p) for p in t.split("/")]
    except ValueError:
        parts = []
    if len(parts) == 1:
        spec = DecoderSpec.from_accuracy(parts[0]) if 0 <= parts[0] <= 1 else None
    elif len(parts) == 2 and all(0 <= p <= 1 for p in parts):
        spec = DecoderSpec(sensitivity=parts[0], specificity=parts[1])
    else:
        spec = None
    if spec is None:
        raise AgentInputError(
            f"--errp {text!r} is not understood: use none, an accuracy such as 0.9, "
            "or sensitivity/specificity such as 0.7/0.95"
        )
    return spec


class _NoisyOracle:
    """Common part: a boolean ground-truth table plus simulated decoding noise."""

    error_table: np.ndarray

    def __init__(
        self,
        *,
        accuracy: float = 1.0,
        sensitivity: float | None = None,
        specificity: float | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.decoder = DecoderSpec(
            sensitivity=float(accuracy if sensitivity is None else sensitivity),
            specificity=float(accuracy if specificity is None else specificity),
        )
        noisy = self.decoder.sensitivity < 1.0 or self.decoder.specificity < 1.0
        if noisy and rng is None:
            raise AgentInputError(
                "a noisy ErrP model needs rng=numpy.random.default_rng(seed) "
                "(randomness is always passed explicitly)"
            )
        self.rng = rng
        # P(report error | truth) per truth value, used for vectorised sampling.
        self._p_report = np.array(
            [1.0 - self.decoder.specificity, self.decoder.sensitivity], dtype=float
        )

    def is_error(self, state: int, action: int) -> bool:
        """Noise-free ground truth: is (state, action) an error?"""
        return bool(self.error_table[state, action])

    def observe(self, state: int, action: int) -> float:
        """One simulated decoding of (state, action): 1.0 (ErrP detected) or 0.0."""
        p = self._p_report[int(self.error_table[state, action])]
        if p >= 1.0:
            return 1.0
        if p <= 0.0:
            return 0.0
        return 1.0 if self.rng.random() < p else 0.0

    def p_error(self, move: Move) -> float | None:
        """:class:`~agent.errp_source.ErrPSource` interface: decode one executed move."""
        return self.observe(move.state, move.action)

    def expected_report(self) -> np.ndarray:
        """P(report error) per (state, action) under the simulated noise."""
        return self._p_report[self.error_table.astype(np.intp)]


class DistanceErrPModel(_NoisyOracle):
    """ErrP when a move does not reduce the Manhattan distance to the goal.

    ``final`` is an error everywhere except at the goal; a move bumping into a wall (no
    change) is an error.

    Parameters
    ----------
    world : GridWorld
    accuracy : float
        Sets sensitivity and specificity when those are not given.
    sensitivity, specificity : float, optional
    rng : numpy.random.Generator, optional
        Required when the decoder is noisy.
    """

    def __init__(
        self,
        world: GridWorld,
        *,
        accuracy: float = 1.0,
        sensitivity: float | None = None,
        specificity: float | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(
            accuracy=accuracy, sensitivity=sensitivity, specificity=specificity, rng=rng
        )
        self.world = world
        xy = world.all_coords()
        gx, gy = world.goal
        dist = np.abs(xy[:, 0] - gx) + np.abs(xy[:, 1] - gy)
        table = dist[world.next_state] >= dist[:, None]
        table[:, FINAL] = True
        table[world.goal_state, FINAL] = False
        table.setflags(write=False)
        self.error_table = table


class TrajectoryErrPModel(_NoisyOracle):
    """ErrP when a (state, action) pair is not demonstrated or follows a demo backwards.

    Parameters
    ----------
    world : GridWorld
    demonstrations : Demonstration or iterable of Demonstration
    accuracy, sensitivity, specificity, rng
        As in :class:`DistanceErrPModel`.

    Raises
    ------
    AgentInputError
        When two demonstrations traverse the same edge in opposite directions (the model
        would then call a demonstrated move an error).
    """

    def __init__(
        self,
        world: GridWorld,
        demonstrations: Demonstration | Iterable[Demonstration],
        *,
        accuracy: float = 1.0,
        sensitivity: float | None = None,
        specificity: float | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        super().__init__(
            accuracy=accuracy, sensitivity=sensitivity, specificity=specificity, rng=rng
        )
        self.world = world
        demos = (
            [demonstrations] if isinstance(demonstrations, Demonstration) else list(demonstrations)
        )
        if not demos:
            raise AgentInputError("TrajectoryErrPModel needs at least one demonstration")
        self.demonstrations = tuple(demos)
        demonstrated = np.zeros((world.n_states, world.n_actions), dtype=bool)
        edges: set[tuple[int, int]] = set()
        for demo in demos:
            for s, a in demo.pairs:
                demonstrated[s, a] = True
                s2 = int(world.next_state[s, a])
                if s2 != s:
                    edges.add((s, s2))
        # A move s -> s2 is backwards when some demonstration moves s2 -> s.
        backwards = np.zeros_like(demonstrated)
        for s, s2 in edges:
            backwards[s2, world.next_state[s2] == s] = True
        clash = demonstrated & backwards
        if clash.any():
            s, a = (int(v) for v in np.argwhere(clash)[0])
            raise AgentInputError(
                f"the demonstrations move {ACTIONS[a]} from {world.coords(s)} and also the "
                "opposite way along the same edge: remove one of the two"
            )
        table = ~demonstrated | backwards
        table.setflags(write=False)
        self.error_table = table
