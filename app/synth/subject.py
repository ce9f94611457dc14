"""The synthetic subject on LSL: an EEG outlet and a ground-truth marker outlet.

:class:`SyntheticSubject` runs one worker thread that paces chunks of
:class:`~app.synth.signal.EEGGenerator` on a :class:`~app.clock.StreamClock` (sample ``k`` is
stamped ``t0 + k / sfreq`` on the timeline, so at ``speed > 1`` samples come faster than real
time and every waveform keeps its latency in stream time).

* **Closed loop** (default): a second thread listens to the agent's moves stream
  (:mod:`app.markers` format). For every move it asks the trajectory ErrP model of the agent
  package whether the subject perceives an error, publishes ``"error"``/``"correct"`` on
  ``{name}-truth`` stamped with the move marker's own timestamp, and injects the response
  into the EEG.
* **Open loop** (``open_loop=True``): the subject scripts its own moves, one every 1.5–2 s
  with ~20 % errors (the calibration protocol), and publishes only the truth markers.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pylsl

from app.clock import StreamClock
from app.errors import UserError, worker_failure
from app.lsl_info import close_outlets, marker_info, stream_info
from app.markers import CORRECT_LABEL, EEG_TYPE, ERROR_LABEL, MARKER_TYPE, parse_move
from app.synth.signal import EEGGenerator

#: Label of the optional sample-counter channel (proves that no sample is lost).
INDEX_CHANNEL = "sample_index"


@dataclass(frozen=True, slots=True)
class TruthEvent:
    """One labelled move: its timeline timestamp, label and (closed loop) move id."""

    timestamp: float
    error: bool
    move_id: int | None


class SyntheticSubject:
    """A person wearing a cap, on LSL.

    Parameters
    ----------
    rng : numpy.random.Generator
        All randomness (signal and scripted moves); the same seed gives the same stream.
    name : str
        EEG stream name; the truth stream is ``{name}-truth``.
    n_channels, sfreq : int, float
        Cap size (16–64) and sampling rate.
    clock : StreamClock | None
        Session timeline; real time by default.
    open_loop : bool
        Script moves instead of listening to an agent.
    moves_stream : str
        Closed loop: name of the agent's moves stream.
    trajectory : int
        Closed loop: demonstrated trajectory (``agent/data/trajectories.toml``) whose ErrP
        model decides what the subject perceives as an error.
    error_rate, interval : float, (float, float)
        Open loop: fraction of erroneous moves and the range of time between moves.
    duration : float | None
        Stop by itself after this many timeline seconds.
    chunk_seconds : float
        Wall-clock period of pushed chunks.
    source_id : str | None
        LSL source id of the EEG stream (``{source_id}-truth`` for the truth stream).
    index_channel : bool
        Append a ``sample_index`` channel (type MISC) counting samples from 0.
    **signal_kwargs
        Fields of :class:`~app.synth.signal.SignalParams` (``snr=...``).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        name: str = "errp-irl-synth",
        n_channels: int = 32,
        sfreq: float = 512.0,
        clock: StreamClock | None = None,
        open_loop: bool = False,
        moves_stream: str = "errp-irl-moves",
        trajectory: int = 1,
        error_rate: float = 0.2,
        interval: tuple[float, float] = (1.5, 2.0),
        duration: float | None = None,
        chunk_seconds: float = 0.02,
        source_id: str | None = None,
        index_channel: bool = False,
        **signal_kwargs: float,
    ) -> None:
        try:
            self.generator = EEGGenerator(rng, n_channels, sfreq, **signal_kwargs)
        except (ValueError, TypeError) as exc:
            raise UserError(f"synthetic subject: {exc}") from None
        if not 0 <= error_rate <= 1:
            raise UserError(f"--error-rate must be between 0 and 1, got {error_rate}")
        if not 0 < interval[0] <= interval[1]:
            raise UserError(f"move interval must be 0 < low <= high, got {interval}")
        self.name = name
        self.truth_name = f"{name}-truth"
        self.sfreq = float(sfreq)
        self.clock = clock or StreamClock()
        self.open_loop = open_loop
        self.moves_stream = moves_stream
        self.error_rate = error_rate
        self.interval = interval
        self.duration = duration
        self.chunk_seconds = chunk_seconds
        self.source_id = source_id or f"{name}-eeg"
        self.index_channel = index_channel
        self._move_rng = np.random.default_rng(rng.integers(0, 2**63 - 1))
        self._error_model = None if open_loop else self._make_error_model(trajectory)

        self.ch_names = list(self.generator.ch_names)
        if index_channel:
            self.ch_names.append(INDEX_CHANNEL)
        self.truth: list[TruthEvent] = []
        self.n_pushed = 0
        self.t0: float | None = None
        self.connected_to_agent = threading.Event()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._started = threading.Event()
        self._threads: list[threading.Thread] = []
        self._error: BaseException | None = None
        self._eeg_outlet: pylsl.StreamOutlet | None = None
        self._truth_outlet: pylsl.StreamOutlet | None = None

    @staticmethod
    def _make_error_model(trajectory: int):
        from agent.demonstrations import load_trajectory
        from agent.errp_models import TrajectoryErrPModel
        from agent.gridworld import GridWorld

        world = GridWorld()
        return TrajectoryErrPModel(world, load_trajectory(trajectory, world))

    # -- lifecycle ---------------------------------------------------------------------
    def start(self) -> SyntheticSubject:
        """Create the outlets and start streaming (returns at once)."""
        if self._threads:
            raise RuntimeError("the synthetic subject is already running")
        types = [EEG_TYPE] * self.generator.n_channels
        units = ["microvolts"] * self.generator.n_channels
        if self.index_channel:
            types.append("MISC")
            units.append("samples")
        info = stream_info(
            self.name,
            EEG_TYPE,
            self.ch_names,
            self.sfreq,
            self.source_id,
            units=units,
            ch_types=types,
            model="synthetic subject",
        )
        self._eeg_outlet = pylsl.StreamOutlet(info, chunk_size=0, max_buffered=360)
        self._truth_outlet = pylsl.StreamOutlet(
            marker_info(self.truth_name, f"{self.source_id}-truth")
        )
        self._stop.clear()
        self._threads = [threading.Thread(target=self._guard(self._run_eeg), daemon=True)]
        if not self.open_loop:
            self._threads.append(threading.Thread(target=self._guard(self._run_moves), daemon=True))
        for th in self._threads:
            th.start()
        self._started.wait(5.0)
        return self

    def stop(self) -> None:
        """Stop streaming, close the outlets, and re-raise an error of a worker."""
        self._stop.set()
        for th in self._threads:
            th.join(timeout=5.0)
        self._threads = []
        close_outlets((self._eeg_outlet, self._truth_outlet))
        self._eeg_outlet = None  # destroying the outlet makes it vanish from the network
        self._truth_outlet = None
        self.check()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the end of ``duration``; return True when finished."""
        deadline = None if timeout is None else time.monotonic() + timeout
        for th in self._threads:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            th.join(left)
        self.check()
        return not any(th.is_alive() for th in self._threads)

    @property
    def running(self) -> bool:
        """Whether the EEG worker is streaming."""
        return bool(self._threads) and self._threads[0].is_alive()

    def check(self) -> None:
        """Re-raise in the caller an exception that ended a worker thread."""
        if self._error is not None:
            err, self._error = self._error, None
            raise worker_failure("synthetic subject", err)

    def __enter__(self) -> SyntheticSubject:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _guard(self, fn):
        def run() -> None:
            try:
                fn()
            except BaseException as exc:  # handed to the caller by check()
                self._error = exc
                self._stop.set()

        return run

    # -- events ------------------------------------------------------------------------
    def add_move(self, timestamp: float, error: bool, move_id: int | None = None) -> None:
        """Label a move shown at timeline ``timestamp`` and evoke the subject's response."""
        assert self._truth_outlet is not None and self.t0 is not None
        self._truth_outlet.push_sample([ERROR_LABEL if error else CORRECT_LABEL], timestamp)
        with self._lock:
            self.generator.add_event(timestamp - self.t0, error)
            self.truth.append(TruthEvent(timestamp, error, move_id))

    # -- workers -----------------------------------------------------------------------
    def _run_eeg(self) -> None:
        outlet = self._eeg_outlet
        assert outlet is not None
        gen = self.generator
        self.t0 = t0 = self.clock.now()
        next_move = t0 + 1.0 + self._move_rng.uniform(*self.interval) if self.open_loop else None
        end = None if self.duration is None else t0 + self.duration
        self._started.set()
        while not self._stop.is_set():
            now = self.clock.now()
            if end is not None:
                now = min(now, end)
            while next_move is not None and next_move <= now:
                self.add_move(next_move, bool(self._move_rng.random() < self.error_rate))
                next_move += self._move_rng.uniform(*self.interval)
            n_due = int((now - t0) * self.sfreq) + 1 - gen.n_generated
            if n_due > 0:
                with self._lock:
                    first = gen.n_generated
                    data = gen.generate(n_due).T
                if self.index_channel:
                    idx = np.arange(first, first + n_due, dtype=np.float64)[:, None]
                    data = np.hstack([data, idx])
                last_stamp = t0 + (first + n_due - 1) / self.sfreq
                outlet.push_chunk(data.astype(np.float32), last_stamp)
                self.n_pushed += n_due
            if end is not None and now >= end:
                # the end of --duration ends the moves listener too, so join() returns
                self._stop.set()
                break
            time.sleep(self.chunk_seconds)

    def _run_moves(self) -> None:
        model = self._error_model
        inlet = None
        while not self._stop.is_set():
            if inlet is None:
                found = pylsl.resolve_bypred(
                    f"name='{self.moves_stream}' and type='{MARKER_TYPE}'", minimum=1, timeout=0.5
                )
                inlet = _open_moves(found)
                if inlet is None:
                    continue
                self.connected_to_agent.set()
            try:
                # min_samples=1: wake as soon as a move arrives (not at the timeout)
                texts, stamps = inlet.pull_chunk(timeout=0.1, min_samples=1)
            except pylsl.util.LostError:
                inlet = None
                self.connected_to_agent.clear()
                continue
            if not stamps:
                continue
            for (text,), ts in zip(texts, stamps, strict=True):
                move = parse_move(text)
                if move is None:
                    continue
                self.add_move(float(ts), model.is_error(move.state, move.action), move.move_id)


def _open_moves(found: list[pylsl.StreamInfo]) -> pylsl.StreamInlet | None:
    """An inlet on the newest of the moves streams found (``None``: none could be opened).

    Between two sessions of the two-terminal workflow the old session's outlet may still be
    listed, or vanish while we connect: that is a retry, never the end of the subject.
    recover=False: when the agent's outlet goes away we hear it (LostError) and resolve by
    name again, which also finds a new session's outlet.
    """
    for info in sorted(found, key=lambda i: i.created_at(), reverse=True):
        inlet = pylsl.StreamInlet(info, max_buflen=60, recover=False)
        try:
            inlet.open_stream(timeout=2.0)
        except (pylsl.util.LostError, pylsl.util.TimeoutError):
            inlet.close_stream()
            continue
        return inlet
    return None


def default_source_id(name: str) -> str:
    """The EEG source id the CLI uses for a subject called ``name``."""
    return f"{name}-eeg"
