"""The in-process decoder as a decision port: EEG and moves in by call, P(error) out.

:class:`InProcessDecoder` feeds :class:`decoder.online.OnlineDecoder` (the same causal chain
calibration used) with the EEG source's samples, is told each move's marker time directly by
the session loop (never read back from the session's own moves stream), and returns each
decision as soon as the move's epoch window is covered. It does not time moves out: the
session core decides "late" (:class:`app.session.core.Pacing`), and the decoder drops the
markers the core has given up on, with the same timeout.

It also watches its own scores: :class:`decoder.drift.ScoreDriftMonitor` tests the last
decoded moves' scores against the calibration's two classes, and a drift (the scores fit no
mix of them: a gain change, a new cap, a changed person) is a ``warning`` event in the agent log
and a logged warning, once per episode; :attr:`InProcessDecoder.drift` is the summary's
``score_drift``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from app.errors import UserError
from app.session.ports import PortDecision

logger = logging.getLogger(__name__)

#: Seconds of EEG after which the decoder checks once that the amplitudes are EEG in µV.
UNITS_CHECK_SECONDS = 10.0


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


class InProcessDecoder:
    """Decodes every move of a session from the EEG the session loop pushes.

    Parameters
    ----------
    model : decoder.model.ErrPModel
        Calibrated model (channels, rate, chain, classifier).
    ch_names : sequence of str
        Channels of the EEG source, in its row order.
    sfreq : float
        Rate of the EEG source.
    stream : str
        Name of the EEG source (for messages).
    decision_timeout : float
        The core's timeout after a window's end (markers older than that are dropped).
    units : sequence of str, optional
        Unit of each channel of the EEG source as its stream states it (same order as
        ``ch_names``; ``"microvolts"``, ``"mV"``, ``"V"``, MNE-LSL's ``"-6"``...). The decoder
        scales to microvolts with :mod:`decoder.units`; ``None`` means microvolts.
    on_event : callable, optional
        Gets ``{"event": "decoder-start", "first_sample": t}`` with the first EEG sample
        decoded (a replay starts there, so its causal filter sees the same history).
    keep_epochs : int
        Epochs of the latest decoded moves kept for refits in the session
        (:class:`decoder.online.OnlineDecoder`; :mod:`app.session.coadaptation`).
    """

    def __init__(
        self,
        model: Any,
        ch_names: Sequence[str],
        sfreq: float,
        *,
        stream: str = "EEG",
        decision_timeout: float = 1.0,
        units: Sequence[str] | None = None,
        on_event: Callable[[dict], None] | None = None,
        keep_epochs: int = 0,
    ) -> None:
        from decoder.online import OnlineDecoder

        if abs(float(sfreq) - float(model.sfreq)) > 1e-6 * max(1.0, model.sfreq):
            raise UserError(
                f"EEG stream {stream!r} runs at {sfreq:g} Hz but the decoder model was "
                f"calibrated at {model.sfreq:g} Hz: recalibrate at {sfreq:g} Hz"
            )
        self.model = model
        self.rows = channel_index(list(model.ch_names), list(ch_names), stream)
        row_units = None if not units else [list(units)[r] for r in self.rows]
        self.decoder = OnlineDecoder(model, units=row_units, keep_epochs=keep_epochs)
        self.stream = stream
        self._units_checked = False
        self.decision_timeout = float(decision_timeout)
        self.decision_cost_ms: list[float] = []
        self.first_sample: float | None = None
        self._on_event = on_event
        self._drift = None
        reference = (model.metrics or {}).get("score_model")
        if reference:
            from decoder.drift import ScoreDriftMonitor

            self._drift = ScoreDriftMonitor(reference)
        self._warm_up()

    def _warm_up(self) -> None:
        # The classifier's first call pays for lazy imports and allocations (~1 s wall on a
        # busy machine): pay it now, not on the session's first move.
        if self.model.pipeline is None:
            return  # untrained: nothing to decode until the session's first fit
        epocher = self.decoder.epocher
        epoch, _ = epocher.cut(np.zeros((len(self.model.ch_names), epocher.n_samples)))
        self.model.p_error(epoch[None])

    def set_model(self, model: Any) -> None:
        """Decide later moves with ``model`` (a refit in the session, same chain); the score
        drift check restarts on its calibration (a refit's out-of-fold score model)."""
        self.decoder.set_model(model)
        self.model = model
        reference = (model.metrics or {}).get("score_model")
        if reference:
            from decoder.drift import ScoreDriftMonitor

            self._drift = ScoreDriftMonitor(reference)
        else:
            self._drift = None

    def show(self, move_id: int, timestamp: float) -> None:
        self.decoder.add_marker(move_id, timestamp)

    def push(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        if self.first_sample is None:
            self.first_sample = float(timestamps[0])
            if self._on_event is not None:
                self._on_event(
                    {
                        "event": "decoder-start",
                        "time": float(timestamps[0]),
                        "first_sample": self.first_sample,
                    }
                )
        self.decoder.push(np.asarray(data)[self.rows], timestamps)
        if not self._units_checked and self.decoder.seconds_pushed >= UNITS_CHECK_SECONDS:
            # Once, at session start: a stream whose stated unit is wrong decodes nothing.
            self._units_checked = True
            warning = self.decoder.units_warning(UNITS_CHECK_SECONDS)
            if warning is not None and self._on_event is not None:
                self._on_event(
                    {"event": "warning", "time": float(timestamps[-1]),
                     "message": f"EEG stream {self.stream!r}: {warning}"}
                )  # fmt: skip

    def add_truth(self, move_id: int, error: bool, now: float) -> None:
        """What a move really was (the session's ground truth): the labelled drift check."""
        if self._drift is not None:
            self._warn_drift(self._drift.add_truth(move_id, error), now, move_id)

    def _warn_drift(self, warning: str | None, now: float, move_id: int) -> None:
        if warning is None:
            return
        message = f"EEG stream {self.stream!r}: {warning}: recalibrate"
        logger.warning(message)
        if self._on_event is not None:
            self._on_event(
                {"event": "warning", "time": float(now), "move": int(move_id), "message": message}
            )

    @property
    def drift(self) -> dict | None:
        """The score-drift check so far (``None``: the model has no score model)."""
        return None if self._drift is None else self._drift.report()

    def poll(self, now: float) -> list[PortDecision]:
        t0 = time.perf_counter()
        decisions = self.decoder.poll()
        cost = (time.perf_counter() - t0) * 1000.0
        # The core has timed these out already (same timeout): forget them.
        self.decoder.expire(now, self.decision_timeout)
        decided = sum(d.p_error is not None for d in decisions)
        if decided:
            self.decision_cost_ms += [cost / decided] * decided
        if self._drift is not None:
            for d in decisions:
                if d.p_error is not None:
                    self._warn_drift(self._drift.update(d.move_id, d.p_error), now, d.move_id)
        return [PortDecision(d.move_id, d.p_error, d.reason, d.window_end) for d in decisions]
