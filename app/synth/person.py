"""The synthetic person without LSL: EEG made on demand up to a time, moves seen by a call.

:class:`SimulatedSubject` joins :class:`~app.synth.signal.EEGGenerator` to the trajectory
ErrP model of the agent package. The in-process session loop (``errp-irl simulate --task
closed-loop``, the demo) reads it directly; :class:`app.synth.subject.SyntheticSubject` puts
the same object on LSL. Sample ``k`` is at ``t0 + k / sfreq`` on the session timeline.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.errors import UserError
from app.synth.signal import EEGGenerator


@dataclass(frozen=True, slots=True)
class TruthEvent:
    """One labelled move: its timeline timestamp, label and move id."""

    timestamp: float
    error: bool
    move_id: int | None


def trajectory_error_model(trajectory: int | str, trajectories_file: str | Path | None = None):
    """The agent package's trajectory ErrP model: what the subject perceives as an error.

    ``trajectories_file``: the file the session's demonstration comes from (``None`` or
    ``""``: the packaged one), so the subject intends the trajectory the agent is shown.
    """
    from agent.demonstrations import load_trajectory
    from agent.errp_models import TrajectoryErrPModel
    from agent.gridworld import GridWorld

    world = GridWorld()
    path = trajectories_file or None
    return TrajectoryErrPModel(world, load_trajectory(trajectory, world, path))


class SimulatedSubject:
    """A person wearing a cap, watching the agent: pure computation, no thread, no LSL.

    Parameters
    ----------
    rng : numpy.random.Generator
        All randomness of the signal.
    n_channels, sfreq : int, float
        Cap size (16–64) and sampling rate.
    trajectory : int, optional
        Demonstrated trajectory whose ErrP model decides what :meth:`see` perceives as an
        error (``None``: only :meth:`add_event` with explicit labels).
    trajectories_file : str or Path, optional
        File holding ``trajectory`` (default: the packaged trajectories).
    t0 : float
        Timeline time of the first sample.
    **signal_kwargs
        Fields of :class:`~app.synth.signal.SignalParams` (``snr=...``).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        n_channels: int = 32,
        sfreq: float = 512.0,
        trajectory: int | None = 1,
        trajectories_file: str | Path | None = None,
        t0: float = 0.0,
        **signal_kwargs: float,
    ) -> None:
        try:
            self.generator = EEGGenerator(rng, n_channels, sfreq, **signal_kwargs)
        except (ValueError, TypeError) as exc:
            raise UserError(f"synthetic subject: {exc}") from None
        self.error_model = (
            None if trajectory is None else trajectory_error_model(trajectory, trajectories_file)
        )
        self.sfreq = float(sfreq)
        self.t0 = float(t0)
        self.ch_names = list(self.generator.ch_names)
        self.truth: list[TruthEvent] = []

    @property
    def n_generated(self) -> int:
        return self.generator.n_generated

    def see(self, move_id: int, state: int, action: int, timestamp: float) -> TruthEvent:
        """The subject watches a move shown at ``timestamp``; returns what it perceived."""
        if self.error_model is None:
            raise RuntimeError("this subject has no trajectory ErrP model: use add_event")
        return self.add_event(timestamp, bool(self.error_model.is_error(state, action)), move_id)

    def add_event(self, timestamp: float, error: bool, move_id: int | None = None) -> TruthEvent:
        """Evoke the response to a move shown at ``timestamp`` (error or not)."""
        self.generator.add_event(timestamp - self.t0, error)
        event = TruthEvent(float(timestamp), bool(error), move_id)
        self.truth.append(event)
        return event

    def samples_due(self, now: float) -> int:
        """Samples stamped at or before ``now`` that are not generated yet."""
        # The guard keeps a sample stamped exactly at ``now`` due when ``now - t0`` rounds a
        # hair below a whole number of periods (``(t0 + 30) - t0`` can be 29.999999999996).
        return max(0, int((now - self.t0) * self.sfreq + 1e-6) + 1 - self.generator.n_generated)

    def generate(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` samples: ``(data (n_channels, n) µV, timestamps (n,))``."""
        first = self.generator.n_generated
        data = self.generator.generate(n)
        ts = self.t0 + (first + np.arange(data.shape[1])) / self.sfreq
        return data, ts

    def read_until(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Every sample up to timeline time ``now``."""
        return self.generate(self.samples_due(now))
