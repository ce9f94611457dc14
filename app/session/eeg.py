"""EEG sources of a session loop: a live LSL stream, or the simulated subject in process.

* :class:`ReceiverSource` adapts the acquisition thread of :mod:`app.streams.receivers`
  (ring buffer, gap/loss detection, auto-resume). It keeps its own read position in the
  receiver's sample counter, so nothing is read twice and nothing is skipped.
* :class:`SimulatedEEG` generates the :class:`~app.synth.person.SimulatedSubject`'s samples
  up to the step's time and lets it see each move (a loop watcher); with a publisher it also
  puts them on LSL so LabRecorder and the recorder hear the subject.
* :class:`BlockCapture` keeps every sample of a block for calibrating on it at once.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import numpy as np

from app.errors import UserError
from app.session.state import StreamHealth
from app.streams.clock import StreamClock
from app.streams.markers import MoveMarker
from app.streams.rate import RateMonitor
from app.streams.ring_buffer import RingBuffer

if TYPE_CHECKING:
    from app.streams.receivers import StreamReceiver

logger = logging.getLogger(__name__)


class ReceiverSource:
    """EEG source over an :class:`app.streams.receivers.StreamReceiver`.

    Parameters
    ----------
    receiver : app.streams.receivers.StreamReceiver
        A started receiver of the EEG stream.
    clock : StreamClock
        Session timeline (for the measured rate and latency).
    """

    def __init__(self, receiver: StreamReceiver, clock: StreamClock) -> None:
        self.receiver = receiver
        self.clock = clock
        self.name = str(receiver.name)
        self.ch_names = list(receiver.ch_names)
        # as the stream description states them (the decoder scales to µV: decoder.units)
        self.units = list(receiver.units)
        self.ch_types = list(receiver.ch_types)
        self.sfreq = float(receiver.sfreq)
        self._read = int(receiver.n_samples)
        self.rate = RateMonitor(self.name, self.sfreq) if self.sfreq > 0 else None
        self._last_stamp: float | None = None
        self._refused: UserError | None = None

    def read(self, now: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Samples since the previous call (µV, channels as rows) and their timestamps."""
        data, ts, self._read = self.receiver.get_since(self._read)
        if ts.size:
            self._last_stamp = float(ts[-1])
        self._judge_rate(self.clock.now() if now is None else now)
        return data, ts

    def _judge_rate(self, now: float) -> None:
        if self.rate is None:
            return
        if not self.flowing:
            self.rate.restart()  # a lost or stalled stretch says nothing about the rate
            return
        verdict = self.rate.update(now, self._read, self._last_stamp)
        if verdict is None or verdict.level == "ok":
            return
        if verdict.level == "warning":
            logger.warning(verdict.message)
        else:
            self._refused = UserError(verdict.message)

    @property
    def flowing(self) -> bool:
        """Samples arrive: neither lost nor stalled (a stalled source pauses the agent too)."""
        return self.receiver.status == "connected"

    @property
    def stream_info(self) -> Any:
        """The ``pylsl.StreamInfo`` of the receiver's opened stream (``None`` until open): what
        the recorder subscribes to."""
        inlet = self.receiver.inlet
        return None if inlet is None else inlet.stream_info

    @property
    def state(self) -> str:
        """``"connected"``, ``"stalled"``, ``"lost"``... (the receiver's status)."""
        return str(self.receiver.status)

    def wait(self, timeout: float) -> bool:
        """Block until samples newer than the last read arrive (``timeout`` wall seconds)."""
        buffer = self.receiver.buffer
        return buffer is not None and buffer.wait_for(self._read + 1, timeout)

    @property
    def connected(self) -> bool:
        return bool(self.receiver.connected)

    def check(self) -> None:
        """Re-raise an error of the acquisition worker, or refuse a stream whose delivered
        rate is more than 10 % off its declared one."""
        self.receiver.check()
        if self._refused is not None:
            raise self._refused

    def recent(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        data, ts = self.receiver.get_data(seconds)
        return ts, data

    def health(self) -> StreamHealth:
        lat = self.receiver.latency()
        return StreamHealth(
            name=self.name,
            connected=self.connected,
            nominal_rate=self.sfreq,
            measured_rate=float(self.receiver.measured_rate()),
            gaps=len(self.receiver.gaps),
            lost_samples=int(self.receiver.n_missing),
            latency_ms_p50=None if lat is None else lat[0] * 1000.0,
            latency_ms_p99=None if lat is None else lat[1] * 1000.0,
        )


class SimulatedEEG:
    """The simulated subject as an EEG source (and a loop watcher: it sees every move).

    Parameters
    ----------
    person : app.synth.person.SimulatedSubject
        The subject (its ``t0`` is the timeline time of its first sample).
    publisher : app.synth.subject.SubjectPublisher, optional
        Also publish the EEG and truth on LSL (the live demo); ``None`` offline.
    scope_seconds : float
        History kept for the GUI's scope.
    """

    def __init__(self, person, publisher=None, scope_seconds: float = 6.0) -> None:
        self.person = person
        self.publisher = publisher
        self.name = publisher.name if publisher is not None else "simulated-subject"
        self.ch_names = list(person.ch_names)
        self.sfreq = float(person.sfreq)
        self.units: list[str] | None = None  # microvolts
        self._scope = RingBuffer(len(self.ch_names), int(scope_seconds * self.sfreq))
        self._truth: list[tuple[int, bool]] = []
        self.n_samples = 0

    def read(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        data, ts = self.person.read_until(now)
        if ts.size:
            # What an amplifier's float32 stream (and its recording) carries: the decoder
            # sees exactly the samples a replay of the recording will see.
            data32 = data.astype(np.float32)
            data = data32.astype(np.float64)
            self._scope.write(data32.T, ts)
            self.n_samples += ts.size
            if self.publisher is not None:
                self.publisher.publish_eeg(data32.T, ts)
        return data, ts

    def see(self, marker: MoveMarker, timestamp: float) -> None:
        """Loop watcher: the subject watches the move."""
        event = self.person.see(marker.move_id, marker.state, marker.action, timestamp)
        self._truth.append((marker.move_id, event.error))
        if self.publisher is not None:
            self.publisher.publish_truth(event)

    def poll(self) -> list[tuple[int, bool]]:
        """Truth source: what the subject perceived since the last call."""
        out, self._truth = self._truth, []
        return out

    #: Samples are made on demand: the source never stalls.
    flowing = True
    state = "connected"

    def health(self) -> StreamHealth:
        return StreamHealth(self.name, True, self.sfreq, self.sfreq)

    def recent(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        data, ts = self._scope.read_last(int(seconds * self.sfreq))
        return ts, data

    def wait(self, timeout: float) -> bool:
        import time

        time.sleep(max(0.0, timeout))  # samples are made on demand: nothing to wait for
        return True

    def check(self) -> None:
        return None


class BlockCapture:
    """Every EEG sample of a session block, kept in memory for calibrating on it at once.

    The session loop hands it each chunk it reads (``capture(data, timestamps)``).
    """

    def __init__(self, ch_names: list[str], sfreq: float, name: str = "EEG") -> None:
        self.ch_names = list(ch_names)
        self.sfreq = float(sfreq)
        self.name = name
        self._data: list[np.ndarray] = []
        self._ts: list[np.ndarray] = []

    def __call__(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        self._data.append(np.asarray(data, dtype=np.float64))
        self._ts.append(np.asarray(timestamps, dtype=np.float64))

    @property
    def n_samples(self) -> int:
        return sum(t.size for t in self._ts)

    def to_raw(self, events: list[tuple[float, str]]):
        """An MNE ``Raw`` (volts) of the block with ``events`` ``(timestamp, label)`` annotated.

        Marker times are mapped through the sample timestamps, so a gap in the stream does
        not shift the markers after it.
        """
        import mne

        from app.errors import UserError

        if not self._ts:
            raise UserError(f"no EEG sample was received from {self.name!r}")
        data = np.concatenate(self._data, axis=1)
        ts = np.concatenate(self._ts)
        info = mne.create_info(list(self.ch_names), self.sfreq, "eeg")
        raw = mne.io.RawArray(data * 1e-6, info, verbose="error")
        inside = [(t, d) for t, d in events if ts[0] <= t <= ts[-1]]
        if inside:
            index = np.arange(ts.size, dtype=np.float64)
            onsets = [np.interp(t, ts, index) / self.sfreq for t, _ in inside]
            raw.set_annotations(
                mne.Annotations(onsets, np.zeros(len(inside)), [d for _, d in inside])
            )
        return raw
