"""The live decoder: EEG and move markers in, ``[move_id, p_error]`` out on the ErrP stream.

One worker thread feeds new EEG samples to :class:`decoder.online.OnlineDecoder` (the same
causal chain calibration used), registers every move marker it hears on the moves stream,
and publishes each decision the moment the move's epoch window is covered. An error in the
worker is kept and re-raised in the caller by :meth:`DecoderService.check`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from app.clock import StreamClock
from app.errors import UserError
from app.markers import MARKER_TYPE, parse_move
from app.session.live_source import SyncedInlet, errp_outlet, resolve_one
from app.session.state import StreamHealth


class EEGFeed(Protocol):
    """New EEG samples from an acquisition (see :mod:`app.session.feeds`)."""

    name: str
    ch_names: list[str]
    sfreq: float

    def read_new(self) -> tuple[np.ndarray, np.ndarray]:
        """Samples since the last call: ``(data (n_channels, n) in µV, timestamps (n,))``."""
        ...

    @property
    def connected(self) -> bool:
        """Whether samples are flowing."""
        ...

    def health(self) -> StreamHealth:
        """Rate, gaps, losses, latency."""
        ...

    def recent(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        """The last ``seconds`` of samples: ``(timestamps (n,), data (n_channels, n))``."""
        ...

    def wait(self, timeout: float) -> bool:
        """Block until new samples arrive or ``timeout`` wall seconds pass."""
        ...

    def check(self) -> None:
        """Re-raise an error of the acquisition."""
        ...


@dataclass(frozen=True, slots=True)
class PublishedDecision:
    """A decision as the decoder published it."""

    move_id: int
    p_error: float | None
    reason: str | None
    marker_time: float
    window_end: float
    published: float


def channel_index(model_channels: list[str], stream_channels: list[str], stream: str) -> np.ndarray:
    """Row of each model channel in the stream; refuse a stream that lacks some."""
    where = {name: i for i, name in enumerate(stream_channels)}
    missing = [c for c in model_channels if c not in where]
    if missing:
        raise UserError(
            f"EEG stream {stream!r} lacks channels {', '.join(missing[:5])} the decoder model "
            "was calibrated on: use the montage of the calibration or recalibrate"
        )
    return np.array([where[c] for c in model_channels], dtype=np.intp)


class DecoderService:
    """Decodes every move marker of a session from a live EEG feed.

    Parameters
    ----------
    model : decoder.model.ErrPModel
        Calibrated model (channels, rate, chain, classifier).
    feed : EEGFeed
        New samples of the EEG stream.
    clock : StreamClock
        Session timeline (decision stamps, timeouts).
    moves_stream : str
        Name of the marker stream to decode moves from.
    errp_stream : str
        Name of the ErrP outlet to create.
    source_id : str
        LSL ``source_id`` of the outlet.
    decision_timeout : float
        Timeline seconds after a window's end before a move is declared undecodable.
    on_event : callable, optional
        Gets ``{"event": "decoder-start", "first_sample": t}`` when the first EEG sample is
        decoded (the offline replay starts there, so its causal filter sees the same history).
    """

    def __init__(
        self,
        model: object,
        feed: EEGFeed,
        clock: StreamClock,
        *,
        moves_stream: str = "errp-irl-moves",
        errp_stream: str = "errp-irl-errp",
        source_id: str = "errp-irl",
        decision_timeout: float = 1.0,
        on_event: Callable[[dict], None] | None = None,
    ) -> None:
        from decoder.online import OnlineDecoder

        if abs(float(feed.sfreq) - float(model.sfreq)) > 1e-6 * max(1.0, model.sfreq):
            raise UserError(
                f"EEG stream {feed.name!r} runs at {feed.sfreq:g} Hz but the decoder model was "
                f"calibrated at {model.sfreq:g} Hz: recalibrate at {feed.sfreq:g} Hz"
            )
        self.model = model
        self.feed = feed
        self.clock = clock
        self.rows = channel_index(list(model.ch_names), list(feed.ch_names), feed.name)
        self.decoder = OnlineDecoder(model)
        self.decision_timeout = float(decision_timeout)
        self.moves_stream = moves_stream
        self.outlet = errp_outlet(errp_stream, f"{source_id}-errp")
        self.published: dict[int, PublishedDecision] = {}
        self.markers_seen = 0
        self._inlet: SyncedInlet | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self.decision_cost_ms: list[float] = []
        self.first_sample: float | None = None
        self._on_event = on_event
        self._warm_up()

    def _warm_up(self) -> None:
        # The classifier's first call pays for lazy imports and allocations (~1 s wall on a
        # busy machine): pay it now, not on the session's first move.
        epocher = self.decoder.epocher
        epoch, _ = epocher.cut(np.zeros((len(self.model.ch_names), epocher.n_samples)))
        self.model.p_error(epoch[None])

    # -- lifecycle ---------------------------------------------------------------------------
    def connect(self, timeout: float = 10.0) -> None:
        """Resolve and open the moves marker stream."""
        info = resolve_one(self.moves_stream, MARKER_TYPE, timeout)
        self._inlet = SyncedInlet(info, timeout)

    def start(self) -> None:
        """Start the worker thread (after :meth:`connect`)."""
        if self._inlet is None:
            raise RuntimeError("call connect() before start()")
        self._thread = threading.Thread(target=self._run, name="errp-decoder", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the worker and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._inlet is not None:
            self._inlet.close()

    def check(self) -> None:
        """Re-raise an error the worker (or the acquisition) died of."""
        if self._error is not None:
            raise self._error
        self.feed.check()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def reason_for(self, move_id: int) -> str | None:
        """Why the decoder could not decode ``move_id`` (``None`` if it could or is unknown)."""
        with self._lock:
            d = self.published.get(move_id)
        return None if d is None else d.reason

    # -- the worker --------------------------------------------------------------------------
    def step(self) -> int:
        """One pass: new samples, new markers, due decisions. Returns decisions published."""
        data, ts = self.feed.read_new()
        if ts.size:
            if self.first_sample is None:
                self.first_sample = float(ts[0])
                if self._on_event is not None:
                    self._on_event(
                        {
                            "event": "decoder-start",
                            "time": self.clock.now(),
                            "first_sample": self.first_sample,
                        }
                    )
            self.decoder.push(np.asarray(data)[self.rows], ts)
        if self._inlet is not None:
            texts, stamps = self._inlet.pull_chunk()
            for text, t in zip(texts, stamps, strict=True):
                marker = parse_move(text[0])
                if marker is not None:
                    self.decoder.add_marker(marker.move_id, float(t))
                    self.markers_seen += 1
        t0 = time.perf_counter()
        decisions = self.decoder.poll()
        cost = (time.perf_counter() - t0) * 1000.0
        decisions += self.decoder.expire(self.clock.now(), self.decision_timeout)
        for d in decisions:
            p = d.p_error if d.p_error is not None else math.nan
            now = self.clock.now()
            self.outlet.push_sample([float(d.move_id), float(p)], now)
            with self._lock:
                self.published[d.move_id] = PublishedDecision(
                    d.move_id, d.p_error, d.reason, d.marker_time, d.window_end, now
                )
            if d.p_error is not None:
                self.decision_cost_ms.append(cost / max(1, len(decisions)))
        return len(decisions)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self.step() == 0:
                    # Woken by the next EEG chunk: a decision is taken as soon as the
                    # samples that end its window are in.
                    self.feed.wait(0.005)
        except BaseException as exc:  # handed to the caller by check()
            self._error = exc
