"""Online decoding, driven step by step: push samples, add markers, poll decisions.

No threads and no clock of its own: the caller (the live session, a replay, a test) pushes
chunks with their timestamps and asks for decisions. Samples are filtered as they arrive with
the model's :class:`~decoder.preprocessing.CausalFilter` and cut with its
:class:`~decoder.epochs.Epocher`, the same objects calibration uses, so P(error) online equals
P(error) offline for the same samples.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from decoder.errors import DecoderInputError
from decoder.model import ErrPModel
from decoder.quality import ChannelQuality, assess_channels
from decoder.reasons import DECODER_REASONS, Undecodable
from decoder.units import implausible_amplitude, scale_to_uv, scales_to_uv

#: Every reason a decision can carry (``None`` when decoded).
DECISION_REASONS = DECODER_REASONS


@dataclass(frozen=True)
class Decision:
    """The decoder's verdict on one move.

    Attributes
    ----------
    move_id : int
        Id of the move whose marker this answers.
    p_error : float or None
        P(error | epoch); ``None`` when the epoch could not be decoded.
    reason : str or None
        Why ``p_error`` is missing: ``"rejected: amplitude"``, ``"gap"`` (samples missing in
        the window), ``"non-finite"`` (a NaN/inf sample in the window), ``"warm-up"`` (the
        window starts less than :data:`~decoder.preprocessing.WARMUP_SECONDS` after the
        filter started or restarted), ``"flat channel"`` (a channel of the average reference
        was flat in the window: the move is undecodable rather than decoded from a poisoned
        reference), ``"late"`` (the window is older than the buffer) or
        ``"timeout"``.
    marker_time : float
        Marker timestamp (stream clock).
    window_end : float
        ``marker_time + tmax``.
    """

    move_id: int
    p_error: float | None
    reason: str | None
    marker_time: float
    window_end: float


class OnlineDecoder:
    """Causal filter, ring buffer and classifier for one EEG stream.

    Parameters
    ----------
    model : ErrPModel
        Calibrated model; chunks hold its ``ch_names`` in order.
    units : sequence of str or None
        Unit of each row of the chunks as the stream states it (``"microvolts"``, ``"mV"``,
        ``"V"``, MNE-LSL's ``"-6"``...; :mod:`decoder.units`); ``None`` means microvolts.
        Samples are scaled to the model's unit before anything else.
    buffer_seconds : float
        Filtered history kept for markers that arrive after their samples.
    gap_factor : float
        A step between consecutive timestamps inside a window larger than this many sample
        periods makes the window a ``"gap"``.
    adapt_after : int or None
        Unsupervised adaptation at session start (:func:`decoder.adaptation.adapt`): once this
        many epochs were decoded, re-centre the model on them and move the threshold to
        follow their P(error); later decisions use the adapted :attr:`model` and
        :attr:`threshold`. ``None``: no adaptation.
    keep_epochs : int
        Keep the cut epoch of up to this many of the latest decoded moves in :attr:`kept`
        (move id -> ``(n_picks, n_times)``), for refits in the session
        (:mod:`decoder.refit`); 0 keeps none. A model without a classifier
        (:func:`decoder.refit.untrained_model`) decides every move ``"untrained"`` and
        keeps its epoch.
    """

    def __init__(
        self,
        model: ErrPModel,
        buffer_seconds: float = 30.0,
        gap_factor: float = 2.5,
        units: list[str] | None = None,
        adapt_after: int | None = None,
        keep_epochs: int = 0,
    ) -> None:
        self.model = model
        self.keep_epochs = int(keep_epochs)
        self.kept: dict[int, np.ndarray] = {}
        self.adapt_after = adapt_after
        self._seen: list[np.ndarray] = []  # decoded epochs kept until adaptation
        n_ch = len(model.ch_names)
        if units is None:
            self.scale = np.ones(n_ch)
            self.missing_units: list[int] = []
        else:
            if len(units) != n_ch:
                raise DecoderInputError(
                    f"{len(units)} units for the model's {n_ch} channels: give one per row"
                )
            factors, self.missing_units = scales_to_uv(list(units))
            self.scale = factors / scale_to_uv(model.units)
        self.filter = model.make_filter()
        self.epocher = model.make_epocher()
        self.sfreq = float(model.sfreq)
        self.n_channels = len(model.ch_names)
        window = self.epocher.n_samples + abs(self.epocher.offset)
        self.capacity = max(int(buffer_seconds * self.sfreq), 2 * window)
        # A ring buffer: sample k (counted from the first pushed) lives at k % capacity, so a
        # push never moves the history (copying 30 s of 64 channels costs milliseconds).
        self._data = np.zeros((self.n_channels, self.capacity))
        self._raw = np.zeros((self.n_channels, self.capacity))  # scaled, unfiltered (health)
        self._age = np.full(self.capacity, -1, dtype=np.int64)
        self._ts = np.zeros(self.capacity)
        self.counts = dict.fromkeys(DECISION_REASONS, 0)
        self.counts["decoded"] = 0
        self._total = 0  # samples pushed since the start
        self._last_ts = -np.inf
        self._gap = gap_factor / self.sfreq
        self._pending: list[tuple[float, int]] = []  # (time, move_id), sorted by time

    @property
    def seconds_pushed(self) -> float:
        """Seconds of samples pushed so far."""
        return self._total / self.sfreq

    @property
    def threshold(self) -> float:
        """Current threshold (the adapted one after adaptation)."""
        return self.model.threshold

    @property
    def adapted(self) -> bool:
        """Whether the session-start adaptation has happened."""
        return "adapted" in self.model.metrics

    def set_model(self, model: ErrPModel) -> None:
        """Decide later moves with ``model`` (a refit): the same channels, rate, filter and
        epoch window, so the running filter and the kept epochs stay valid."""
        old = self.model
        same = (
            list(model.ch_names) == list(old.ch_names)
            and model.sfreq == old.sfreq
            and model.filter == old.filter
            and model.epochs == old.epochs
        )
        if not same:
            raise DecoderInputError(
                "a refit model must keep the running model's channels, rate, filter and "
                "epoch window"
            )
        self.model = model

    @property
    def pending(self) -> int:
        """Markers not decided yet."""
        return len(self._pending)

    def push(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        """Filter and buffer a chunk.

        Parameters
        ----------
        data : ndarray, shape (n_channels, n_samples)
            Raw samples in the stream's units (``units``), channels in the model's order.
            A non-finite sample (NaN, inf, beyond float32) is a gap: the filter restarts
            after it and windows touching it are ``"non-finite"``.
        timestamps : ndarray, shape (n_samples,)
            Their timestamps (seconds, increasing).
        """
        data = np.array(data, dtype=np.float64)
        ts = np.asarray(timestamps, dtype=np.float64).ravel()
        if data.ndim != 2 or data.shape[0] != self.n_channels:
            raise DecoderInputError(
                f"chunk of shape {data.shape}: the model expects {self.n_channels} channels "
                f"({', '.join(self.model.ch_names[:6])}...) as rows"
            )
        if ts.size != data.shape[1]:
            raise DecoderInputError(
                f"{ts.size} timestamps for {data.shape[1]} samples: give one per sample"
            )
        if ts.size == 0:
            return
        if not np.all(np.isfinite(ts)):
            raise DecoderInputError("timestamps must be finite numbers")
        if ts[0] < self._last_ts or np.any(np.diff(ts) < 0):
            raise DecoderInputError("timestamps go backwards: push chunks in time order")
        with np.errstate(over="ignore", invalid="ignore"):
            data *= self.scale[:, None]
        y, age = self.filter.process_with_age(data)
        n, cap = ts.size, self.capacity
        if n > cap:  # the chunk alone overfills the buffer: keep its tail
            self._total += n - cap
            y, age, data, ts, n = y[:, -cap:], age[-cap:], data[:, -cap:], ts[-cap:], cap
        i = self._total % cap
        first = min(n, cap - i)
        for buf, new in ((self._data, y), (self._raw, data), (self._age, age), (self._ts, ts)):
            buf[..., i : i + first] = new[..., :first]
            if first < n:
                buf[..., : n - first] = new[..., first:]
        self._total += n
        self._last_ts = float(ts[-1])

    def _span(self, start: int, stop: int, data: bool | np.ndarray = True) -> np.ndarray:
        """Samples ``start:stop`` (absolute indices within the buffer), in time order.

        ``data``: ``True`` the filtered data, ``False`` the timestamps, or a buffer.
        """
        buf = data if isinstance(data, np.ndarray) else (self._data if data else self._ts)
        cap = self.capacity
        a, b = start % cap, (stop - 1) % cap + 1
        if stop - start <= cap - a:
            return buf[..., a : a + (stop - start)]
        return np.concatenate([buf[..., a:], buf[..., :b]], axis=-1)

    def add_marker(self, move_id: int, time: float) -> None:
        """Register a move marker at ``time`` (same clock as the sample timestamps)."""
        bisect.insort(self._pending, (float(time), int(move_id)))

    def poll(self) -> list[Decision]:
        """Decisions for every pending marker whose window is covered by pushed samples."""
        out: list[Decision] = []
        still: list[tuple[float, int]] = []
        for t, move_id in self._pending:
            d = self._try_decide(t, move_id)
            if d is None:
                still.append((t, move_id))
            else:
                out.append(d)
                self.counts[d.reason or "decoded"] += 1
        self._pending = still
        return out

    def health(self, seconds: float = 10.0, line_freq: float | None = None) -> ChannelQuality:
        """Quality of each channel over the last ``seconds`` of unfiltered samples (µV).

        The same rule as calibration (:func:`decoder.quality.assess_channels`): a channel
        that went flat, railed or noisy is flagged.
        """
        n = min(self._total, self.capacity, max(2, int(seconds * self.sfreq)))
        raw = self._span(self._total - n, self._total, self._raw) if n else np.zeros((0, 0))
        return assess_channels(
            raw.reshape(self.n_channels, -1), self.sfreq, list(self.model.ch_names), line_freq
        )

    def units_warning(self, seconds: float = 10.0) -> str | None:
        """One line when the stream's amplitudes are not plausible EEG in microvolts."""
        q = self.health(seconds)
        return implausible_amplitude(q.rms_uv, q.ch_names)

    def expire(self, now: float, timeout: float) -> list[Decision]:
        """Give up on markers whose window ended more than ``timeout`` seconds before ``now``."""
        out, still = [], []
        tmax = self.model.epochs.tmax
        for t, move_id in self._pending:
            if now - (t + tmax) > timeout:
                out.append(Decision(move_id, None, Undecodable.TIMEOUT, t, t + tmax))
            else:
                still.append((t, move_id))
        self._pending = still
        return out

    def _try_decide(self, t: float, move_id: int) -> Decision | None:
        window_end = t + self.model.epochs.tmax
        total = self._total
        oldest = max(0, total - self.capacity)
        if total == 0 or self._last_ts < t:
            return None  # the sample nearest the marker may not have arrived yet
        ts_all = self._span(oldest, total, data=False)
        if t < ts_all[0] - 0.5 / self.sfreq:
            return Decision(move_id, None, Undecodable.LATE, t, window_end)
        i = int(np.searchsorted(ts_all, t))
        if i > 0 and (i == ts_all.size or t - ts_all[i - 1] <= ts_all[i] - t):
            i -= 1
        start = self.epocher.start_index(oldest + i)
        stop = start + self.epocher.n_samples
        if stop > total:
            return None
        if start < oldest:
            return Decision(move_id, None, Undecodable.LATE, t, window_end)
        ts = ts_all[start - oldest : stop - oldest]
        if ts.size > 1 and np.max(np.diff(ts)) > self._gap:
            return Decision(move_id, None, Undecodable.GAP, t, window_end)
        age = int(self._span(start, start + 1, self._age)[0])
        epoch, reason = self.epocher.cut(
            self._span(start, stop), age, self._span(start, stop, self._raw)
        )
        if reason is not None:
            return Decision(move_id, None, reason, t, window_end)
        if self.keep_epochs or self.model.pipeline is None:
            self.kept[move_id] = epoch
            while len(self.kept) > max(self.keep_epochs, 1):
                del self.kept[next(iter(self.kept))]  # the oldest: dicts keep insertion order
        if self.model.pipeline is None:
            return Decision(move_id, None, Undecodable.UNTRAINED, t, window_end)
        if self.adapt_after and not self.adapted:
            self._seen.append(epoch)
            if len(self._seen) >= self.adapt_after:
                from decoder.adaptation import adapt

                self.model = adapt(self.model, np.stack(self._seen))
                self._seen = []
        p = float(self.model.p_error(epoch[None])[0])
        return Decision(move_id, p, None, t, window_end)
