"""The one guarded LSL inlet: resolve → open → clock correction → pull → loss → re-resolve.

Every part of the project that listens to LSL (the EEG acquisition, the recorder, the
synthetic subject's moves listener, a decoder's or a truth stream read by a session) goes
through :class:`Inlet`, so there is one answer to "what happens when the stream is absent, is
slow to open, or goes away":

* absent at :meth:`Inlet.open`: one :class:`~app.errors.UserError` line naming what is visible;
* an open that times out or meets a vanishing outlet (a stale resolver entry) is not an
  error: :meth:`Inlet.try_open` returns ``False`` and the caller tries again later;
* a loss while pulling: liblsl's silent recovery is off (``recover=False``), so the loss is
  seen at once (status ``"lost"``, an event); the next pulls look for the stream again
  with short lookups, by source id — or by the original query when
  ``follow="query"`` (a new agent outlet of the same name) — and check that it came back with
  the same shape.

The inlet itself has no thread (like mne-lsl's ``connect(acquisition_delay=None)`` +
``acquire()``): the caller pulls. :class:`app.streams.worker.Worker` runs a pull loop in a
thread where one is wanted (:mod:`app.streams.receivers`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pylsl

from app.errors import UserError
from app.streams.info import StreamDescription, describe, predicate, resolve

#: liblsl post-processing for acquisition: offset to the local clock, monotonic order,
#: thread safety (dejittering is added per inlet).
CLOCKSYNC = pylsl.proc_clocksync | pylsl.proc_monotonize | pylsl.proc_threadsafe

#: Statuses of an :class:`Inlet`.
STATUSES = ("disconnected", "connected", "lost", "closed")


@dataclass(frozen=True, slots=True)
class InletEvent:
    """A change of an inlet's state, stamped with the local LSL clock."""

    time: float
    kind: str  # "connected", "lost", "resumed"
    message: str


class Inlet:
    """A guarded LSL inlet, pulled by its caller.

    Parameters
    ----------
    name, stype, source_id : str, optional
        Which stream (any combination); ignored when ``info`` is given.
    info : pylsl.StreamInfo, optional
        An already resolved stream (the recorder resolves continuously itself).
    timeout : float
        Seconds to wait for the stream at :meth:`open` and for opening it.
    max_buflen : int
        Seconds (samples for irregular streams: hundreds) liblsl buffers for this inlet.
    processing : int
        liblsl processing flags (:data:`CLOCKSYNC`, ``| pylsl.proc_dejitter``, or 0 to keep
        the sender's timestamps as they are, as a recorder does).
    fixed_offset : bool
        Measure the clock offset once when opening and add it to every timestamp (what a
        session wants for a marker or decision stream: liblsl's own ``proc_clocksync``
        measures lazily inside the first pull, blocking it ~0.6 s). Over one session the
        offset between two machines' monotonic clocks drifts by far less than a sample.
    follow : {"source_id", "query"}
        After a loss, look for the same source (default) or anything matching the original
        name/type query (the synthetic subject follows a new session's moves outlet).
    reconnect : bool
        Look for the stream again after a loss (``False``: the caller opens a new inlet; the
        recorder does, from its discovery thread).
    on_event : callable, optional
        Called with every :class:`InletEvent` (from whichever thread pulls).
    """

    def __init__(
        self,
        name: str | None = None,
        stype: str | None = None,
        source_id: str | None = None,
        *,
        info: pylsl.StreamInfo | None = None,
        timeout: float = 5.0,
        max_buflen: int = 60,
        processing: int = 0,
        fixed_offset: bool = False,
        follow: str = "source_id",
        reconnect: bool = True,
        on_event: Callable[[InletEvent], None] | None = None,
    ) -> None:
        if follow not in ("source_id", "query"):
            raise ValueError(f"follow must be source_id or query, got {follow!r}")
        self.query = {"name": name, "stype": stype, "source_id": source_id}
        self.timeout = float(timeout)
        self.max_buflen = int(max_buflen)
        self.processing = int(processing)
        self.fixed_offset = fixed_offset
        self.follow = follow
        self.reconnect = reconnect
        self.on_event = on_event
        self.info_xml = ""
        self.stream_info: pylsl.StreamInfo | None = None  # the full description, once open
        self.status = "disconnected"
        self.description: StreamDescription | None = None
        self.offset = 0.0
        self.n_losses = 0
        self._resolved = info
        self._inlet: pylsl.StreamInlet | None = None
        self._resolver: pylsl.ContinuousResolver | None = None
        self._next_lookup = 0.0
        self._uid = ""
        self._lost_uid = ""
        self._lost_at = -np.inf

    # -- opening -----------------------------------------------------------------------
    def open(self, timeout: float | None = None) -> Inlet:
        """Resolve and open the stream, or raise a one-line :class:`UserError`."""
        wait = self.timeout if timeout is None else float(timeout)
        info = self._resolved or resolve(**self.query, timeout=wait)
        try:
            self._attach(info, wait)
        except (pylsl.util.TimeoutError, pylsl.util.LostError):
            raise UserError(
                f"{describe(info)} was found but could not be opened within {wait:g} s: is its "
                "sender still running?"
            ) from None
        return self

    def try_open(self, timeout: float = 0.5, open_timeout: float = 2.0) -> bool:
        """Look for the stream for up to ``timeout`` s and open it; ``False`` if not (yet).

        Never raises for a stream that is absent, vanishing or slow to open; the caller
        simply tries again (this is what a listener that waits for a sender calls).
        """
        if self.status == "connected":
            return True
        if self._resolved is not None and self.status == "disconnected":
            candidates = [self._resolved]
        else:
            candidates = self._candidates(predicate(**self.query), timeout)
        for info in candidates:
            try:
                self._attach(info, min(self.timeout, open_timeout))
                return True
            except (pylsl.util.TimeoutError, pylsl.util.LostError):
                continue  # a stale entry of a vanished outlet
        return False

    def _candidates(self, pred: str, timeout: float) -> list[pylsl.StreamInfo]:
        """Streams matching ``pred`` now (not the one just lost), waiting up to ``timeout`` s.

        ``follow="query"`` (waiting for whichever sender of that name comes next) keeps a
        continuous resolver between calls; a comeback by source id is looked up with
        one-shot resolves of 1 s, at most one every 0.25 s while nothing is found. liblsl
        may still list a vanished outlet for a moment: the one just lost is skipped for 2.5 s
        (it may come back after a mere network break).
        """
        stale = self._lost_uid if time.monotonic() - self._lost_at < 2.5 else ""
        if self.follow == "query":
            if self._resolver is None:
                self._resolver = pylsl.ContinuousResolver(pred=pred, forget_after=2.0)
            deadline = time.monotonic() + timeout
            while True:
                found = [i for i in self._resolver.results() if i.uid() != stale]
                if found or time.monotonic() >= deadline:
                    return found
                time.sleep(0.02)
        if timeout <= 0 and time.monotonic() < self._next_lookup:
            return []
        # liblsl answers a one-shot resolve after ~0.5 s (its first query wave): 1 s, not
        # 0.5 s, or a lookup can miss a stream that is there.
        found = pylsl.resolve_bypred(pred, minimum=1, timeout=max(timeout, 1.0))
        found = [i for i in found if i.uid() != stale]
        if not found:
            self._next_lookup = time.monotonic() + 0.25
        return found

    def _attach(self, info: pylsl.StreamInfo, timeout: float) -> None:
        # recover=False: a loss raises LostError at once instead of a silent reconnection
        inlet = pylsl.StreamInlet(
            info, max_buflen=self.max_buflen, recover=False, processing_flags=self.processing
        )
        try:
            inlet.open_stream(timeout=timeout)
            full = inlet.info(timeout=timeout)
            offset = 0.0
            if self.fixed_offset:
                try:
                    offset = float(inlet.time_correction(timeout=timeout))
                except pylsl.util.TimeoutError:
                    offset = 0.0  # same host: one clock
        except BaseException:
            inlet.close_stream()
            raise
        new = StreamDescription.from_info(full)
        old = self.description
        if old is not None and not old.same_shape(new):
            inlet.close_stream()
            raise UserError(
                f"stream {old.name!r} came back with another shape (channels, rate, format) "
                f"{new.shape} instead of {old.shape}: restart the session"
            )
        self._inlet = inlet
        self.offset = offset
        self.description = new
        self.info_xml = full.as_xml()
        self.stream_info = full
        self._uid = full.uid()
        back = self.status == "lost"
        self.status = "connected"
        if back:
            self._emit("resumed", f"stream {new.name!r} is back")
        else:
            self._emit("connected", f"connected to {describe(full)}")

    # -- pulling -----------------------------------------------------------------------
    def pull(
        self, timeout: float = 0.0, max_samples: int = 1024, min_samples: int = 0
    ) -> tuple[np.ndarray | list, np.ndarray]:
        """What arrived: ``(values, timestamps)``; empty while the stream is lost.

        Numeric streams give ``values`` as an array ``(n_samples, n_channels)``, string
        streams a list of samples. Waits up to ``timeout`` seconds (for ``min_samples``
        samples when given). While lost, a call may also look for the stream again (by source
        id: a lookup of up to 1 s, at most every 0.25 s).
        """
        inlet = self._inlet
        if inlet is None:
            if self.status == "lost" and self.reconnect:
                self._look_for_comeback()
            if self._inlet is None:
                if timeout > 0:
                    time.sleep(timeout)
                return self._empty()
            inlet = self._inlet
        numeric = self.description is not None and self.description.channel_format != "string"
        try:
            kwargs = {"timeout": timeout, "max_samples": max_samples}
            if min_samples:
                kwargs["min_samples"] = min_samples
            if numeric:
                values, stamps = inlet.pull_chunk(as_numpy=True, **kwargs)
            else:
                values, stamps = inlet.pull_chunk(**kwargs)
        except pylsl.util.LostError:
            self._lose()
            return self._empty()
        stamps = np.asarray(stamps, dtype=np.float64)
        if self.offset:
            stamps = stamps + self.offset
        return values, stamps

    def _empty(self) -> tuple[np.ndarray | list, np.ndarray]:
        d = self.description
        if d is not None and d.channel_format != "string":
            return np.zeros((0, d.n_channels), dtype=np.float32), np.zeros(0)
        return [], np.zeros(0)

    def _lose(self) -> None:
        self.n_losses += 1
        old, self._inlet = self._inlet, None
        if old is not None:
            old.close_stream()
        self.status = "lost"
        self._lost_uid, self._lost_at = self._uid, time.monotonic()
        name = self.description.name if self.description else self.name
        self._emit("lost", f"stream {name!r} lost: waiting for it to come back")

    def _look_for_comeback(self) -> None:
        d = self.description
        if self.follow == "source_id" and d is not None and d.source_id:
            pred = f"source_id='{d.source_id}'"
        else:
            pred = predicate(**self.query)
        for info in self._candidates(pred, 0.0):
            try:
                self._attach(info, min(self.timeout, 2.0))
                return
            except (pylsl.util.TimeoutError, pylsl.util.LostError):
                continue

    def time_correction(self, timeout: float = 0.2) -> float | None:
        """The current clock offset of the sender (``None`` when not measurable now)."""
        if self._inlet is None:
            return None
        try:
            return float(self._inlet.time_correction(timeout=timeout))
        except (pylsl.util.TimeoutError, pylsl.util.LostError):
            return None

    # -- state -------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        """Whether samples can flow."""
        return self.status == "connected"

    @property
    def name(self) -> str:
        """Name of the stream (the query's before it is resolved)."""
        if self.description is not None:
            return self.description.name
        return str(self.query["name"] or self.query["source_id"] or self.query["stype"])

    def close(self) -> None:
        """Close the inlet (idempotent)."""
        old, self._inlet = self._inlet, None
        if old is not None:
            old.close_stream()
        self._resolver = None
        self.status = "closed"

    def __enter__(self) -> Inlet:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _emit(self, kind: str, message: str) -> None:
        if self.on_event is not None:
            self.on_event(InletEvent(pylsl.local_clock(), kind, message))
