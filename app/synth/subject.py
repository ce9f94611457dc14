"""The synthetic subject on LSL: an EEG outlet and a ground-truth marker outlet.

:class:`SyntheticSubject` puts a :class:`~app.synth.person.SimulatedSubject` on LSL for
another process (``errp-irl synth``). One worker paces its chunks on a
:class:`~app.streams.clock.StreamClock` (sample ``k`` is stamped ``t0 + k / sfreq`` on the
timeline, so at ``speed > 1`` samples come faster than real time and every waveform keeps its
latency in stream time).

* **Closed loop** (default): a second worker listens to the agent's moves stream through
  the guarded :class:`~app.streams.inlet.Inlet` (it follows a new session's outlet of the same
  name). For every move it asks the trajectory ErrP model of the agent package whether the
  subject perceives an error, publishes ``[label, move_id]`` on ``{name}-truth`` stamped with
  the move marker's own timestamp, and injects the response into the EEG.
* **Open loop** (``open_loop=True``): the subject scripts its own moves, one every 1.5–2 s
  with ~20 % errors (the calibration protocol), numbers them itself and publishes only the
  truth markers.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from app.config import Mode
from app.errors import UserError
from app.streams.clock import StreamClock
from app.streams.info import close_outlets, marker_info, stream_info
from app.streams.inlet import Inlet
from app.streams.markers import EEG_TYPE, MARKER_TYPE, format_truth, parse_move
from app.streams.outlet import Outlet
from app.streams.worker import Worker
from app.synth.person import SimulatedSubject, TruthEvent

__all__ = ["INDEX_CHANNEL", "SyntheticSubject", "TruthEvent", "default_source_id"]

#: Label of the optional sample-counter channel (proves that no sample is lost).
INDEX_CHANNEL = "sample_index"


class SubjectPublisher:
    """The subject's two LSL outlets: EEG (µV, labels/units/types) and truth ``[label, id]``.

    Parameters
    ----------
    name : str
        EEG stream name; the truth stream is ``{name}-truth``.
    ch_names : list of str
        EEG channels (an optional sample counter last, typed MISC).
    sfreq : float
        Nominal rate.
    source_id : str
        Source id of the EEG stream (``{source_id}-truth`` for the truth stream).
    """

    def __init__(
        self, name: str, ch_names: list[str], sfreq: float, source_id: str, *, index: bool = False
    ) -> None:
        n_eeg = len(ch_names) - int(index)
        types = [EEG_TYPE] * n_eeg + ["MISC"] * int(index)
        units = ["microvolts"] * n_eeg + ["samples"] * int(index)
        info = stream_info(
            name, EEG_TYPE, ch_names, sfreq, source_id, units=units, ch_types=types,
            model="synthetic subject",
        )  # fmt: skip
        self.name = name
        self.truth_name = f"{name}-truth"
        self.eeg = Outlet(info, chunk_size=0, max_buffered=360)
        self.truth = Outlet(marker_info(self.truth_name, f"{source_id}-truth", channels=2))

    def publish_eeg(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        """Samples ``(n, n_channels)`` float32, stamped ``timestamps`` (regular)."""
        self.eeg.push_chunk(np.ascontiguousarray(data, dtype=np.float32), timestamps)

    def publish_truth(self, event: TruthEvent) -> None:
        self.truth.push_sample(format_truth(event.error, event.move_id), event.timestamp)

    def close(self) -> None:
        """Take both outlets off the network now."""
        self.eeg = self.truth = None  # type: ignore[assignment]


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
    trajectories_file : str, optional
        Closed loop: the trajectories file ``trajectory`` is read from (default packaged).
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
    person : app.synth.recorded.RecordedSubject, optional
        The recorded subject instead of a synthetic one (``n_channels``, ``sfreq``,
        ``trajectory`` and ``signal_kwargs`` are then unused: it was built with its own).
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
        trajectories_file: str | None = None,
        error_rate: float = 0.2,
        interval: tuple[float, float] = (1.5, 2.0),
        duration: float | None = None,
        chunk_seconds: float = 0.02,
        source_id: str | None = None,
        index_channel: bool = False,
        person: object | None = None,
        **signal_kwargs: float,
    ) -> None:
        if not 0 <= error_rate <= 1:
            raise UserError(f"--error-rate must be between 0 and 1, got {error_rate}")
        if not 0 < interval[0] <= interval[1]:
            raise UserError(f"move interval must be 0 < low <= high, got {interval}")
        self.recorded = person is not None
        if person is None:
            person = SimulatedSubject(
                rng,
                n_channels=n_channels,
                sfreq=sfreq,
                trajectory=None if open_loop else trajectory,
                trajectories_file=trajectories_file,
                **signal_kwargs,
            )
        elif not open_loop and getattr(person, "error_model", None) is None:
            raise ValueError("a closed-loop recorded subject needs its trajectory ErrP model")
        self.person = person
        self.name = name
        self.truth_name = f"{name}-truth"
        self.sfreq = float(person.sfreq)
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
        self._next_own_id = 0

        self.ch_names = list(self.person.ch_names)
        if index_channel:
            self.ch_names.append(INDEX_CHANNEL)
        self.n_pushed = 0
        self.t0: float | None = None
        self.connected_to_agent = threading.Event()
        self._lock = threading.Lock()
        self._started = threading.Event()
        self._workers: list[Worker] = []
        self._moves_inlet: Inlet | None = None
        self._end: float | None = None
        self._publisher: SubjectPublisher | None = None
        self._next_move: float | None = None

    @property
    def truth(self) -> list[TruthEvent]:
        """Every labelled move so far."""
        return self.person.truth

    # -- lifecycle ---------------------------------------------------------------------
    def start(self) -> SyntheticSubject:
        """Create the outlets and start streaming (returns at once)."""
        if self._workers:
            raise RuntimeError("the synthetic subject is already running")
        self._publisher = SubjectPublisher(
            self.name, self.ch_names, self.sfreq, self.source_id, index=self.index_channel
        )
        self.t0 = self.person.t0 = self.clock.now()
        if self.open_loop:
            self._next_move = self.t0 + 1.0 + self._move_rng.uniform(*self.interval)
        self._end = None if self.duration is None else self.t0 + self.duration
        self._workers = [Worker(f"synthetic subject {self.name!r}", self._push_due)]
        if not self.open_loop:
            self._moves_inlet = Inlet(
                name=self.moves_stream, stype=MARKER_TYPE, max_buflen=60, follow="query"
            )
            self._workers.append(
                Worker(f"moves listener of {self.name!r}", self._listen, on_exit=self._close)
            )
        for w in self._workers:
            w.start()
        return self

    def stop(self) -> None:
        """Stop streaming, close the outlets, and re-raise an error of a worker."""
        for w in self._workers:
            w.stop()
        workers, self._workers = self._workers, []
        if self._publisher is not None:  # listeners pull the last chunk first
            close_outlets((self._publisher.eeg, self._publisher.truth))
        self._publisher = None  # destroying the outlets makes them vanish from the network
        for w in workers:
            w.check()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the end of ``duration``; return True when finished."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while any(w.alive for w in self._workers):
            self.check()
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(0.02)
        self.check()
        return True

    @property
    def running(self) -> bool:
        """Whether the EEG worker is streaming."""
        return bool(self._workers) and self._workers[0].alive

    def check(self) -> None:
        """Re-raise in the caller an exception that ended a worker thread."""
        for w in self._workers:
            w.check()

    def __enter__(self) -> SyntheticSubject:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- events ------------------------------------------------------------------------
    def add_move(self, timestamp: float, error: bool, move_id: int | None = None) -> None:
        """Label a move shown at timeline ``timestamp`` and evoke the subject's response."""
        publisher = self._publisher
        assert publisher is not None and self.t0 is not None
        if move_id is None:  # open loop: the subject numbers its own moves
            move_id, self._next_own_id = self._next_own_id, self._next_own_id + 1
        with self._lock:
            event = self.person.add_event(timestamp, error, move_id)
        publisher.publish_truth(event)

    # -- workers -----------------------------------------------------------------------
    def _push_due(self) -> bool:
        publisher = self._publisher
        assert publisher is not None
        now = self.clock.now()
        if self._end is not None:
            now = min(now, self._end)
        while self._next_move is not None and self._next_move <= now:
            self.add_move(self._next_move, bool(self._move_rng.random() < self.error_rate))
            self._next_move += self._move_rng.uniform(*self.interval)
        with self._lock:
            first = self.person.n_generated
            data, ts = self.person.generate(self.person.samples_due(now))
        n_due = data.shape[1]
        if n_due > 0:
            data = data.T
            if self.index_channel:
                idx = np.arange(first, first + n_due, dtype=np.float64)[:, None]
                data = np.hstack([data, idx])
            publisher.publish_eeg(data, ts)
            self.n_pushed += n_due
        if self._end is not None and now >= self._end:
            # the end of --duration ends the moves listener too, so join() returns
            for w in self._workers[1:]:
                w.stopping.set()
            return False
        time.sleep(self.chunk_seconds)
        return True

    def _listen(self) -> None:
        inlet = self._moves_inlet
        assert inlet is not None
        if not inlet.connected and not inlet.try_open(timeout=0.5):
            # not there yet, or lost: look again (by name, so a new session's outlet is found)
            self.connected_to_agent.clear()
            return
        self.connected_to_agent.set()
        # min_samples=1: wake as soon as a move arrives (not at the timeout)
        texts, stamps = inlet.pull(timeout=0.1, min_samples=1)
        if not inlet.connected:
            self.connected_to_agent.clear()
            return
        for (text, *_), ts in zip(texts, stamps, strict=True):
            move = parse_move(text)
            if move is None:
                continue
            with self._lock:
                error = bool(self.person.error_model.is_error(move.state, move.action))
                if self.recorded:
                    calibration = move.phase == Mode.CALIBRATION
                    self.person.use_pool("calibration" if calibration else "online")
            self.add_move(float(ts), error, move.move_id)

    def _close(self) -> None:
        if self._moves_inlet is not None:
            self._moves_inlet.close()


def default_source_id(name: str) -> str:
    """The EEG source id the CLI uses for a subject called ``name``."""
    return f"{name}-eeg"
