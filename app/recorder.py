"""Record every stream of a session to one XDF file while it runs (crash-safe).

:class:`Recorder` discovers the streams to record (exact names, a name pattern, source ids
or types), opens one inlet per stream, and in one worker thread pulls every inlet and writes
what arrived to an :class:`~app.xdf_writer.XdfWriter`, flushing to the kernel every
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

from app.errors import UserError, worker_failure
from app.xdf_writer import NUMERIC_FORMATS, XdfWriter

_FORMAT_NAMES = {
    pylsl.cf_float32: "float32",
    pylsl.cf_double64: "double64",
    pylsl.cf_string: "string",
    pylsl.cf_int8: "int8",
    pylsl.cf_int16: "int16",
    pylsl.cf_int32: "int32",
    pylsl.cf_int64: "int64",
}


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
    n_dropped: int = 0  # samples liblsl still held when the stream was lost (not recorded)
    inlet: pylsl.StreamInlet | None = field(default=None, repr=False)
    next_offset: float = 0.0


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
        if not (self.names or self.source_ids or self.pattern or self.types):
            raise UserError("say what to record: stream names, a name pattern, ids or types")
        self.flush_interval = flush_interval
        self.clock_offset_interval = clock_offset_interval
        self.discover_interval = discover_interval
        self.streams: dict[int, RecordedStream] = {}
        self._active: set[str] = set()  # keys with an open inlet (or being handed over)
        self._by_key: dict[str, RecordedStream] = {}
        self._opened: queue.SimpleQueue = queue.SimpleQueue()
        self._opener: threading.Thread | None = None
        self._writer: XdfWriter | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self._resolver: pylsl.ContinuousResolver | None = None
        self._to_add: list[pylsl.StreamInfo] = []

    # -- selection ---------------------------------------------------------------------
    def wants(self, info: pylsl.StreamInfo) -> bool:
        """Whether a stream is one this recorder records."""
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
        return f"{info.source_id()}|{info.name()}|{info.hostname()}|{info.type()}"

    # -- life cycle --------------------------------------------------------------------
    def start(self) -> Recorder:
        """Create the file and start recording (returns at once)."""
        if self._thread is not None:
            raise RuntimeError("the recorder is already running")
        self._writer = XdfWriter(self.path)
        self._resolver = pylsl.ContinuousResolver(forget_after=2.0)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="xdf-recorder", daemon=True)
        self._opener = threading.Thread(target=self._run_opener, name="xdf-opener", daemon=True)
        self._thread.start()
        self._opener.start()
        return self

    def stop(self) -> None:
        """Pull what is left, write the stream footers, close the file."""
        self._stop.set()
        for th in (self._opener, self._thread):
            if th is not None:
                th.join(timeout=10.0)
        self._thread = self._opener = None
        self._resolver = None
        self.check()

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def check(self) -> None:
        """Re-raise in the caller an exception that ended a worker."""
        if self._error is not None:
            raise worker_failure(f"recording to {self.path}", self._error)

    @property
    def failed(self) -> BaseException | None:
        """The error that ended the recording (a full disk...), or ``None``: poll it."""
        return self._error

    @property
    def running(self) -> bool:
        """Whether the worker is recording."""
        return self._thread is not None and self._thread.is_alive()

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

    # -- opener thread: discovery and (re)connection, so the writer never blocks ---------
    def _run_opener(self) -> None:
        try:
            while not self._stop.is_set():
                assert self._resolver is not None
                with self._lock:
                    candidates, self._to_add = self._to_add, []
                candidates += [i for i in self._resolver.results() if self.wants(i)]
                for info in candidates:
                    key = self._key(info)
                    with self._lock:
                        if key in self._active:
                            continue
                    try:
                        # recover=False: a loss raises LostError at once; this thread then
                        # reconnects as soon as the stream is back (liblsl's own recovery
                        # took ~3.5 s here)
                        inlet = pylsl.StreamInlet(
                            info, max_buflen=360, recover=False, processing_flags=0
                        )
                        inlet.open_stream(timeout=2.0)
                        full = inlet.info(timeout=2.0)
                        # the first clock-offset estimate takes ~0.6 s; later ones are
                        # cached by liblsl, so the writer's calls return at once
                        inlet.time_correction(timeout=2.0)
                    except (pylsl.util.TimeoutError, pylsl.util.LostError):
                        continue  # a stale entry of a vanished outlet, or gone again
                    with self._lock:
                        self._active.add(key)
                    self._opened.put((key, inlet, full))
                self._stop.wait(self.discover_interval)
        except BaseException as exc:  # kept for the caller: no silent thread death
            self._error = exc

    def _attach(self, key: str, inlet: pylsl.StreamInlet, full: pylsl.StreamInfo) -> None:
        """Worker side: start writing a newly opened inlet (new stream or a comeback)."""
        writer = self._writer
        assert writer is not None
        rec = self._by_key.get(key)
        fmt = _FORMAT_NAMES.get(full.channel_format())
        if rec is not None and (rec.channel_format, rec.n_channels, rec.sfreq) == (
            fmt,
            full.channel_count(),
            full.nominal_srate(),
        ):
            rec.inlet = inlet
            rec.next_offset = 0.0
            return
        # A comeback with another shape (16 channels instead of 32, another rate or format)
        # is a new XDF stream: appending it to the old one would make the file unreadable.
        if fmt is None:
            inlet.close_stream()
            raise UserError(f"stream {full.name()!r} has an unsupported channel format")
        sid = len(self.streams) + 1
        writer.add_stream(sid, full.as_xml())
        writer.flush()
        rec = RecordedStream(
            stream_id=sid,
            name=full.name(),
            type=full.type(),
            source_id=full.source_id(),
            channel_format=fmt,
            n_channels=full.channel_count(),
            sfreq=full.nominal_srate(),
            inlet=inlet,
        )
        self._by_key[key] = rec
        self.streams[sid] = rec

    # -- writer thread -----------------------------------------------------------------
    def _run(self) -> None:
        writer = self._writer
        assert writer is not None
        try:
            next_flush = time.monotonic() + self.flush_interval
            while not self._stop.is_set():
                self._drain_opened()
                self._pull_all(writer)
                if time.monotonic() >= next_flush:
                    writer.flush()
                    next_flush = time.monotonic() + self.flush_interval
                self._stop.wait(0.02)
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
        except BaseException as exc:  # kept for the caller: no silent thread death
            self._error = exc
        finally:
            for rec in self.streams.values():
                if rec.inlet is not None:
                    with contextlib.suppress(Exception):
                        rec.inlet.close_stream()
                    rec.inlet = None
            writer.close()

    def _drain_opened(self) -> None:
        while True:
            try:
                key, inlet, full = self._opened.get_nowait()
            except queue.Empty:
                return
            self._attach(key, inlet, full)

    def _lose(self, key: str, rec: RecordedStream) -> None:
        assert rec.inlet is not None
        # liblsl (recover=False) refuses to hand out what it buffered once the stream is lost:
        # count it, so a loss is never silent (our own outlets linger before closing, see
        # app.lsl_info.close_outlet, so a clean exit of a source loses nothing).
        with contextlib.suppress(Exception):
            rec.n_dropped += int(rec.inlet.samples_available())
        rec.inlet.close_stream()
        rec.inlet = None
        rec.n_losses += 1
        with self._lock:
            self._active.discard(key)

    def _pull_all(self, writer: XdfWriter) -> None:
        now = time.monotonic()
        for key, rec in list(self._by_key.items()):
            inlet = rec.inlet
            if inlet is None:
                continue
            try:
                self._pull_one(writer, rec, inlet, now)
            except pylsl.util.LostError:
                self._lose(key, rec)

    def _pull_one(
        self, writer: XdfWriter, rec: RecordedStream, inlet: pylsl.StreamInlet, now: float
    ) -> None:
        if now >= rec.next_offset:
            try:
                offset = inlet.time_correction(timeout=0.2)
            except pylsl.util.TimeoutError:
                pass
            else:
                t = pylsl.local_clock()
                rec.offsets.append((t, offset))
                writer.write_clock_offset(rec.stream_id, t, offset)
            rec.next_offset = now + self.clock_offset_interval
        while True:
            if rec.channel_format == "string":
                values, stamps = inlet.pull_chunk(timeout=0.0, max_samples=4096)
                if not stamps:
                    return
                writer.write_strings(rec.stream_id, values, stamps)
                ts = np.asarray(stamps)
            else:
                values, ts = inlet.pull_chunk(timeout=0.0, max_samples=8192, as_numpy=True)
                if len(ts) == 0:
                    return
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
