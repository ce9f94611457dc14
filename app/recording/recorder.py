"""Record every stream of a session to one XDF file while it runs (crash-safe).

:class:`Recorder` discovers the streams to record (exact names, a name pattern, source ids
or types), opens one inlet per stream, and in one worker thread pulls every inlet and writes
what arrived to an :class:`~app.recording.xdf_writer.XdfWriter`, flushing to the kernel every
``flush_interval`` seconds (0.5 s by default): a SIGKILL loses at most that much, and the
file always ends on a chunk boundary so pyxdf, :func:`decoder.readers.read_recording` and
``errp-irl replay`` read it. Like LabRecorder, timestamps are stored as sent (source
clock) together with clock-offset chunks every few seconds; XDF readers apply them.

Streams that appear later (the agent's markers after the EEG) are picked up while
recording; a stream that disappears is reconnected as soon as it is back (same stream in
the file, a gap in its timestamps). Discovery and connection run in a second thread, so the
writer never waits on the network.
"""

from __future__ import annotations

import contextlib
import queue
import re
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pylsl

from app.errors import UserError
from app.recording.xdf_writer import NUMERIC_FORMATS, XdfWriter
from app.streams.info import StreamDescription
from app.streams.inlet import Inlet
from app.streams.worker import Worker


@dataclass
class RecordedStream:
    """What has been recorded of one stream so far."""

    stream_id: int
    name: str
    type: str
    source_id: str
    channel_format: str
    n_channels: int
    sfreq: float
    n_samples: int = 0
    first_timestamp: float | None = None
    last_timestamp: float | None = None
    offsets: list[tuple[float, float]] = field(default_factory=list)
    n_losses: int = 0
    inlet: Inlet | None = field(default=None, repr=False)
    local: LocalStream | None = field(default=None, repr=False)
    next_offset: float = 0.0


class LocalStream:
    """A stream this process publishes itself, written straight into the recording.

    The session hands every sample it pushes to its outlet here too (:meth:`push`), so the
    recorder hears it without opening an inlet on its own process's stream. Thread-safe.
    """

    def __init__(self, info: pylsl.StreamInfo) -> None:
        self.info = info
        self._chunks: list[tuple[object, np.ndarray]] = []
        self._lock = threading.Lock()

    def push(self, values: object, timestamps: np.ndarray | list[float]) -> None:
        """Samples as pushed to the outlet: a list of string samples or ``(n, ch)`` array."""
        with self._lock:
            self._chunks.append((values, np.asarray(timestamps, dtype=np.float64)))

    def drain(self) -> list[tuple[object, np.ndarray]]:
        with self._lock:
            out, self._chunks = self._chunks, []
        return out


class Recorder:
    """Crash-safe XDF recorder of LSL streams.

    Parameters
    ----------
    path : str or Path
        Output ``.xdf`` file (created or overwritten).
    names : iterable of str, optional
        Exact stream names to record.
    pattern : str, optional
        Regular expression a stream name must match (``"^errp-irl"`` records a session).
    source_ids : iterable of str, optional
        Exact source ids to record.
    types : iterable of str, optional
        Restrict to these stream types (with any of the above).
    streams : iterable of pylsl.StreamInfo, optional
        Streams resolved elsewhere (a session's EEG source, a truth stream): recorded by
        identity only (the same outlet, or the same source id, name, host and type when it
        comes back after a loss), never another stream of the same name. With ``session_id``
        and no names, pattern or ids, nothing else is recorded.
    session_id : str, optional
        The session the file belongs to: the header then lists every recorded stream (the
        ``streams`` and this process's :meth:`add_local` ones, see
        :mod:`decoder.session_streams`), so offline tools read only those.
    flush_interval : float
        Seconds between writes to disk (at most this much is lost on SIGKILL).
    clock_offset_interval : float
        Seconds between clock-offset measurements per stream.
    discover_interval : float
        Seconds between looks for new streams.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        names: Iterable[str] | None = None,
        pattern: str | None = None,
        source_ids: Iterable[str] | None = None,
        types: Iterable[str] | None = None,
        streams: Iterable[pylsl.StreamInfo] | None = None,
        session_id: str | None = None,
        flush_interval: float = 0.5,
        clock_offset_interval: float = 5.0,
        discover_interval: float = 0.25,
    ) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".xdf":
            raise UserError(f"the recorder writes XDF: name the file *.xdf, not {self.path.name}")
        if not self.path.parent.is_dir():
            raise UserError(f"folder {self.path.parent} does not exist: create it first")
        self.names = set(names or ())
        self.source_ids = set(source_ids or ())
        self.types = set(types or ())
        try:
            self.pattern = re.compile(pattern) if pattern else None
        except re.error as exc:
            raise UserError(f"invalid stream name pattern {pattern!r}: {exc}") from None
        self.bound = [_Identity.of(i) for i in streams or ()]
        self.session_id = session_id
        chosen = self.names or self.source_ids or self.pattern or self.types or self.bound
        if not chosen and session_id is None:
            raise UserError("say what to record: stream names, a name pattern, ids or types")
        self.flush_interval = flush_interval
        self.clock_offset_interval = clock_offset_interval
        self.discover_interval = discover_interval
        self.streams: dict[int, RecordedStream] = {}
        self._active: set[str] = set()  # keys with an open inlet (or being handed over)
        self._by_key: dict[str, RecordedStream] = {}
        self._opened: queue.SimpleQueue = queue.SimpleQueue()
        self._opener: Worker | None = None
        self._writer: XdfWriter | None = None
        self._thread: Worker | None = None
        self._stop = threading.Event()
        self._next_flush = 0.0
        self._lock = threading.Lock()
        self._resolver: pylsl.ContinuousResolver | None = None
        self._to_add: list[pylsl.StreamInfo] = []
        self._local: set[tuple[str, str]] = set()  # (source_id, name) written directly
        self._local_infos: list[pylsl.StreamInfo] = []

    # -- selection ---------------------------------------------------------------------
    def wants(self, info: pylsl.StreamInfo) -> bool:
        """Whether a stream is one this recorder records."""
        if any(b.matches(info) for b in self.bound):
            return True
        if self.session_id is not None and not (self.names or self.source_ids or self.pattern):
            return False  # a session records what it bound, nothing found by name
        if self.types and info.type() not in self.types:
            return False
        chosen = bool(self.names or self.source_ids or self.pattern)
        if not chosen:
            return True
        return (
            info.name() in self.names
            or info.source_id() in self.source_ids
            or (self.pattern is not None and self.pattern.search(info.name()) is not None)
        )

    @staticmethod
    def _key(info: pylsl.StreamInfo) -> str:
        # Without a source id nothing tells a comeback from another stream of the same
        # name: such a stream is known by its outlet alone.
        sid = info.source_id() or f"uid:{info.uid()}"
        return f"{sid}|{info.name()}|{info.hostname()}|{info.type()}"

    def _header(self) -> str:
        """The file header's list of the session's streams (empty without a session id)."""
        if self.session_id is None:
            return ""
        from decoder.session_streams import header_xml

        with self._lock:
            local = list(self._local_infos)
        listed = [b.as_dict() for b in self.bound] + [_Identity.of(i).as_dict() for i in local]
        return header_xml(self.session_id, listed)

    # -- life cycle --------------------------------------------------------------------
    def start(self) -> Recorder:
        """Create the file and start recording (returns at once)."""
        if self._thread is not None:
            raise RuntimeError("the recorder is already running")
        try:
            self._writer = XdfWriter(self.path, header_extra=self._header())
        except OSError as exc:
            raise UserError(
                f"cannot write {self.path}: {exc.strerror}: free disk space or record elsewhere"
            ) from None
        self._resolver = pylsl.ContinuousResolver(forget_after=2.0)
        self._next_flush = time.monotonic() + self.flush_interval
        self._stop.clear()
        name = f"recorder of {self.path}"
        self._thread = Worker(name, self._write_step, on_exit=self._finish).start()
        self._opener = Worker(f"{name} (stream discovery)", self._open_step).start()
        return self

    def stop(self) -> None:
        """Pull what is left, write the stream footers, close the file."""
        self._stop.set()
        for worker in (self._opener, self._thread):
            if worker is not None:
                worker.stop(timeout=10.0)
        self._resolver = None
        self.check()
        self._thread = self._opener = None

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def check(self) -> None:
        """Re-raise in the caller an exception that ended a worker (the session polls this
        every step)."""
        for worker in (self._thread, self._opener):
            if worker is not None:
                worker.check()

    @property
    def failed(self) -> BaseException | None:
        """The error that ended the recording (a full disk...), or ``None``."""
        return self._thread.error if self._thread is not None else None

    @property
    def running(self) -> bool:
        """Whether the worker is recording."""
        return self._thread is not None and self._thread.alive

    def wait_for_streams(self, n: int, timeout: float) -> bool:
        """Block until ``n`` streams are being recorded; False on timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.check()
            if len(self.streams) >= n:
                return True
            time.sleep(0.02)
        return len(self.streams) >= n

    def add(self, info: pylsl.StreamInfo) -> None:
        """Record a resolved stream even if the selection would not pick it."""
        with self._lock:
            self._to_add.append(info)

    def add_local(self, info: pylsl.StreamInfo) -> LocalStream:
        """Record a stream of this process (``outlet.get_info()``) by direct writes.

        Discovery then never opens an inlet on it: a process does not subscribe to a stream
        it publishes itself.
        """
        local = LocalStream(info)
        key = self._key(info)
        with self._lock:
            self._local.add((info.source_id(), info.name()))
            self._local_infos.append(info)
            self._active.add(key)
        self._opened.put((key, local))
        return local

    # -- opener thread: discovery and (re)connection, so the writer never blocks ---------
    def _open_step(self) -> None:
        assert self._resolver is not None
        with self._lock:
            candidates, self._to_add = self._to_add, []
        candidates += [i for i in self._resolver.results() if self.wants(i)]
        for info in candidates:
            key = self._key(info)
            with self._lock:
                if key in self._active or (info.source_id(), info.name()) in self._local:
                    continue
            # Timestamps as sent (processing 0) with clock offsets written beside them, as
            # LabRecorder does; comebacks are found here, so the writer never waits.
            inlet = Inlet(info=info, max_buflen=360, processing=0, reconnect=False)
            if not inlet.try_open(open_timeout=2.0):
                continue  # a stale entry of a vanished outlet, or gone again
            # the first clock-offset estimate takes ~0.6 s; later ones are cached by liblsl,
            # so the writer's calls return at once
            inlet.time_correction(timeout=2.0)
            with self._lock:
                self._active.add(key)
            self._opened.put((key, inlet))
        self._stop.wait(self.discover_interval)

    def _attach(self, key: str, inlet: Inlet | LocalStream) -> None:
        """Worker side: start writing a newly opened inlet (new stream or a comeback) or a
        local stream."""
        writer = self._writer
        assert writer is not None
        rec = self._by_key.get(key)
        if rec is not None and isinstance(inlet, Inlet) and _same_shape(rec, inlet):
            rec.inlet = inlet
            rec.next_offset = 0.0
            return
        # A comeback with another shape (16 channels instead of 32, another rate or format)
        # is a new XDF stream: appending it to the old one would make the file unreadable.
        if isinstance(inlet, LocalStream):
            d, xml = StreamDescription.from_info(inlet.info), inlet.info.as_xml()
        else:
            assert inlet.description is not None
            d, xml = inlet.description, inlet.info_xml
        if d.channel_format not in NUMERIC_FORMATS and d.channel_format != "string":
            if isinstance(inlet, Inlet):
                inlet.close()
            raise UserError(f"stream {d.name!r} has an unsupported channel format")
        sid = len(self.streams) + 1
        writer.add_stream(sid, xml)
        writer.flush()
        rec = RecordedStream(
            stream_id=sid,
            name=d.name,
            type=d.type,
            source_id=d.source_id,
            channel_format=d.channel_format,
            n_channels=d.n_channels,
            sfreq=d.sfreq,
            inlet=inlet if isinstance(inlet, Inlet) else None,
            local=inlet if isinstance(inlet, LocalStream) else None,
        )
        self._by_key[key] = rec
        self.streams[sid] = rec

    # -- writer thread -----------------------------------------------------------------
    def _write_step(self) -> None:
        writer = self._writer
        assert writer is not None
        self._drain_opened()
        self._pull_all(writer)
        if time.monotonic() >= self._next_flush:
            writer.flush()
            self._next_flush = time.monotonic() + self.flush_interval
        self._stop.wait(0.02)

    def _finish(self) -> None:
        """Last pull, stream footers, close the file (also after an error: what was
        written stays readable)."""
        writer = self._writer
        assert writer is not None
        try:
            if self._thread is None or self._thread.error is None:
                self._drain_opened()
                self._pull_all(writer)
                for rec in self.streams.values():
                    if rec.first_timestamp is not None and rec.last_timestamp is not None:
                        writer.write_footer(
                            rec.stream_id,
                            rec.first_timestamp,
                            rec.last_timestamp,
                            rec.n_samples,
                            rec.offsets,
                        )
        finally:
            for rec in self.streams.values():
                if rec.inlet is not None:
                    with contextlib.suppress(Exception):
                        rec.inlet.close()
                    rec.inlet = None
            writer.close()

    def _drain_opened(self) -> None:
        while True:
            try:
                key, inlet = self._opened.get_nowait()
            except queue.Empty:
                return
            self._attach(key, inlet)

    def _lose(self, key: str, rec: RecordedStream) -> None:
        assert rec.inlet is not None
        rec.inlet.close()
        rec.inlet = None
        rec.n_losses += 1
        with self._lock:
            self._active.discard(key)

    def _pull_all(self, writer: XdfWriter) -> None:
        now = time.monotonic()
        for key, rec in list(self._by_key.items()):
            if rec.local is not None:
                if now >= rec.next_offset:
                    # One clock: offset 0, written like any stream's so readers see the
                    # usual clock-offset chunks.
                    t = pylsl.local_clock()
                    rec.offsets.append((t, 0.0))
                    writer.write_clock_offset(rec.stream_id, t, 0.0)
                    rec.next_offset = now + self.clock_offset_interval
                for values, ts in rec.local.drain():
                    self._write(writer, rec, values, ts)
                continue
            inlet = rec.inlet
            if inlet is None:
                continue
            self._pull_one(writer, rec, inlet, now)
            if inlet.status == "lost":
                self._lose(key, rec)

    def _pull_one(self, writer: XdfWriter, rec: RecordedStream, inlet: Inlet, now: float) -> None:
        if now >= rec.next_offset:
            offset = inlet.time_correction(timeout=0.2)
            if offset is not None:
                t = pylsl.local_clock()
                rec.offsets.append((t, offset))
                writer.write_clock_offset(rec.stream_id, t, offset)
            rec.next_offset = now + self.clock_offset_interval
        string = rec.channel_format == "string"
        while True:
            values, ts = inlet.pull(timeout=0.0, max_samples=4096 if string else 8192)
            if len(ts) == 0:
                return
            self._write(writer, rec, values, ts)

    @staticmethod
    def _write(writer: XdfWriter, rec: RecordedStream, values: object, ts: np.ndarray) -> None:
        if len(ts) == 0:
            return
        if rec.channel_format == "string":
            writer.write_strings(rec.stream_id, values, ts)
        else:
            writer.write_numeric(
                rec.stream_id,
                np.asarray(values, dtype=NUMERIC_FORMATS[rec.channel_format]),
                ts,
                rec.channel_format,
            )
        if rec.first_timestamp is None:
            rec.first_timestamp = float(ts[0])
        rec.last_timestamp = float(ts[-1])
        rec.n_samples += len(ts)


@dataclass(frozen=True)
class _Identity:
    """Who a bound stream is: its outlet (uid) and its source."""

    name: str
    type: str
    source_id: str
    hostname: str
    uid: str

    @classmethod
    def of(cls, info: pylsl.StreamInfo) -> _Identity:
        return cls(info.name(), info.type(), info.source_id(), info.hostname(), info.uid())

    def matches(self, info: pylsl.StreamInfo) -> bool:
        """The same outlet, or (with a source id) the same source back after a loss."""
        if info.uid() == self.uid:
            return True
        same = (info.name(), info.type(), info.hostname()) == (self.name, self.type, self.hostname)
        return bool(self.source_id) and same and info.source_id() == self.source_id

    def as_dict(self) -> dict[str, str]:
        return {"name": self.name, "type": self.type, "source_id": self.source_id, "uid": self.uid}


def _same_shape(rec: RecordedStream, inlet: Inlet) -> bool:
    d = inlet.description
    return d is not None and (d.channel_format, d.n_channels, d.sfreq) == (
        rec.channel_format,
        rec.n_channels,
        rec.sfreq,
    )
