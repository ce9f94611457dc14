"""The edges of a session loop: where EEG, decisions and truth come from, where moves go.

A port is a small object the :class:`~app.session.loop.SessionLoop` calls; what is behind it
(LSL, the in-process decoder, the simulated subject, a recording) is invisible to the loop.

* :class:`EEGSource` — new EEG samples up to a time (:mod:`app.session.eeg`);
  :class:`RealTimeEEG` adds what only a live source has (waiting, its worker, the scope).
* :class:`LoopCore` — what the loop steps: the session core, or a replay's recorded moves.
* :class:`DecisionPort` — moves in, P(error) out: :class:`app.session.decoding.InProcessDecoder`
  (the default), :class:`ErrPStreamDecisions` (a decoder in another process, read from its
  ``ErrP`` stream: ``decoder.remote = true`` in the config) or :class:`NoDecisions`.
* :class:`TruthSource` — ``(move_id, is_error)`` of the synthetic subject.
* :class:`SessionOutlets` — the session's own LSL outlets, so LabRecorder, the recorder and
  other tools hear every stream. The session never reads them back.

One representation of "undecodable" crosses every port: ``p_error is None`` with a
``reason`` string (NaN exists only on the ``ErrP`` LSL stream and is converted at its edge).
"""

from __future__ import annotations

import json
import math
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pylsl

from app.errors import UserError
from app.session.state import Ending, StreamHealth
from app.streams.info import errp_info, marker_info, resolve
from app.streams.inlet import Inlet
from app.streams.markers import (
    ERRP_CHANNELS,
    ERRP_TYPE,
    MARKER_TYPE,
    MoveMarker,
    format_move,
    parse_truth,
)
from app.streams.outlet import Outlet
from decoder.jsonio import to_jsonable


@dataclass(frozen=True, slots=True)
class PortDecision:
    """A decision as a port hands it to the loop (``p_error is None``: see ``reason``).

    ``not_before`` is the move's window end: the loop hands a decision to the agent no
    earlier (the window's last sample can exist up to ~1.5 sample periods before it).
    """

    move_id: int
    p_error: float | None
    reason: str | None = None
    not_before: float = -math.inf


class EEGSource(Protocol):
    """New EEG samples (µV, channels as rows) up to a timeline time: what the loop reads."""

    name: str
    ch_names: list[str]
    sfreq: float
    units: list[str] | None  # per channel as the stream states them; None: microvolts

    def read(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Samples since the last call: ``(data (n_channels, n), timestamps (n,))``."""
        ...

    @property
    def flowing(self) -> bool:
        """Samples arrive (neither lost nor stalled): a source that stops pauses the agent."""
        ...

    @property
    def state(self) -> str:
        """A word for the source's state (``"connected"``, ``"stalled"``, ``"lost"``...)."""
        ...


class RealTimeEEG(EEGSource, Protocol):
    """What only a source on the wall clock has: the real-time runner waits on it, checks
    its worker and shows its last seconds (an offline source has none of this)."""

    def wait(self, timeout: float) -> bool:
        """Block until new samples or ``timeout`` wall seconds."""
        ...

    def check(self) -> None:
        """Re-raise an error of whatever produces the samples."""
        ...

    def health(self) -> StreamHealth: ...

    def recent(self, seconds: float) -> tuple[np.ndarray, np.ndarray]:
        """The last ``seconds``: ``(timestamps (n,), data (n_channels, n))`` (the scope)."""
        ...


class LoopCore(Protocol):
    """What the loop drives: :class:`app.session.core.SessionCore`, or a replay's recorded
    moves (:class:`app.session.replay.RecordedMoves`)."""

    def bind(
        self,
        send_move: Callable[[MoveMarker, float | None], float],
        send_label: Callable[[str, float], None] | None = None,
    ) -> None: ...

    def start(self, now: float) -> None: ...

    def tick(self, now: float) -> None: ...

    def deliver(
        self, move_id: int, p_error: float | None, arrival_time: float, reason: str | None = None
    ) -> bool: ...

    def add_truth(self, move_id: int, is_error: bool) -> None: ...

    def set_stream_state(self, now: float, ok: bool, message: str = "") -> None: ...

    def next_event_time(self) -> float: ...

    def pending_window_ends(self) -> list[float]: ...

    @property
    def finished(self) -> bool: ...

    def abort(self, now: float, reason: Ending) -> None: ...


class DecisionPort(Protocol):
    """Moves in, decisions out."""

    def show(self, move_id: int, timestamp: float) -> None:
        """A move was shown at ``timestamp`` (its marker time)."""
        ...

    def push(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        """New EEG samples (the EEG source's channels, µV)."""
        ...

    def poll(self, now: float) -> list[PortDecision]:
        """Decisions available at ``now``."""
        ...

    def add_truth(self, move_id: int, is_error: bool, now: float) -> None:
        """The true class of a move (a synthetic or recorded subject): the decoder's drift
        check uses it; decisions from elsewhere ignore it."""
        ...

    @property
    def drift(self) -> dict | None:
        """The decoder's score-drift check so far, the summary's ``score_drift`` (``None``:
        no check in this process)."""
        ...


class TruthSource(Protocol):
    """Ground truth of the synthetic subject, by move id."""

    def poll(self) -> list[tuple[int, bool]]: ...


class NoDecisions:
    """No decoder (a first calibration block): every move ends as ``"no-decoder"``."""

    def show(self, move_id: int, timestamp: float) -> None:
        return None

    def push(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        return None

    def poll(self, now: float) -> list[PortDecision]:
        return []

    def add_truth(self, move_id: int, is_error: bool, now: float) -> None:
        return None

    @property
    def drift(self) -> dict | None:
        """No decoder, no drift check."""
        return None


class ErrPStreamDecisions:
    """Decisions of a decoder running in another process, from its ``ErrP`` stream.

    The other decoder listens to the session's moves stream itself and answers
    ``[move_id, p_error]``; NaN (undecodable) becomes ``None`` with reason
    ``"undecodable"`` here, at the edge.
    """

    def __init__(self, name: str, timeout: float = 10.0, own_source_id: str | None = None) -> None:
        # Never the session's own ErrP outlet of the same name (``own_source_id``): a session
        # does not read back what it publishes, and a decoder that is not running must be
        # said, not waited for with no decisions at all.
        info = resolve(name=name, stype=ERRP_TYPE, timeout=timeout, not_source_id=own_source_id)
        self.inlet = Inlet(info=info, timeout=timeout, fixed_offset=True)
        self.inlet.open()
        d = self.inlet.description
        if d is not None and d.n_channels != len(ERRP_CHANNELS):
            self.inlet.close()
            raise UserError(
                f"ErrP stream {name!r} has {d.n_channels} channels, not {len(ERRP_CHANNELS)} "
                f"({', '.join(ERRP_CHANNELS)}): is it an errp-irl decoder's output?"
            )

    def show(self, move_id: int, timestamp: float) -> None:
        return None

    def push(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        return None

    def add_truth(self, move_id: int, is_error: bool, now: float) -> None:
        return None  # the other process's decoder keeps its own drift check

    @property
    def stream_info(self) -> pylsl.StreamInfo | None:
        """The full description of the opened stream (what the recorder subscribes to)."""
        return self.inlet.stream_info

    @property
    def drift(self) -> dict | None:
        """``None``: the other process's decoder keeps its own drift check."""
        return None

    def poll(self, now: float) -> list[PortDecision]:
        values, _ = self.inlet.pull(timeout=0.0)
        out = []
        for move_id, p in np.asarray(values, dtype=np.float64).reshape(-1, 2):
            ok = math.isfinite(p)
            out.append(
                PortDecision(
                    round(move_id), float(p) if ok else None, None if ok else "undecodable"
                )
            )
        return out

    def close(self) -> None:
        self.inlet.close()


class TruthInlet:
    """The synthetic subject's truth stream of another process (``[label, move_id]``)."""

    def __init__(self, name: str, timeout: float = 10.0) -> None:
        self.inlet = Inlet(name=name, stype=MARKER_TYPE, timeout=timeout, fixed_offset=True)
        self.inlet.open()

    @property
    def stream_info(self) -> pylsl.StreamInfo | None:
        """The full description of the opened stream (what the recorder subscribes to)."""
        return self.inlet.stream_info

    def poll(self) -> list[tuple[int, bool]]:
        samples, _ = self.inlet.pull(timeout=0.0)
        return [t for t in (parse_truth(list(s)) for s in samples) if t is not None]

    def close(self) -> None:
        self.inlet.close()


class SessionOutlets:
    """The session's LSL outlets: moves, labels, agent events and the decoder's ``ErrP``.

    Kept across the calibration and online phases of the demo so that listeners (an
    external synthetic subject, LabRecorder) see one moves stream for the whole run. The
    session's recorder gets their samples by :meth:`tap` (never through an inlet).

    Parameters
    ----------
    moves, agent, labels, errp : str or None
        Stream names (``None``: no such outlet).
    source_id : str
        Prefix of the outlets' LSL source ids.
    """

    def __init__(
        self,
        *,
        moves: str,
        agent: str | None = None,
        labels: str | None = None,
        errp: str | None = None,
        source_id: str = "errp-irl",
    ) -> None:
        self.moves_name = moves
        self.session_id = source_id  # names the session in its recording's header
        self._moves = Outlet(marker_info(moves, f"{source_id}-moves"))
        self._agent = self._labels = self._errp = None
        if agent is not None:
            self._agent = Outlet(marker_info(agent, f"{source_id}-agent"))
        if labels is not None:
            self._labels = Outlet(marker_info(labels, f"{source_id}-labels"))
        if errp is not None:
            self._errp = Outlet(errp_info(errp, f"{source_id}-errp"))
        self.next_move_id = 0

    @classmethod
    def from_config(cls, streams: Any) -> SessionOutlets:
        """The outlets a :class:`app.config.StreamsConfig` names.

        Their source ids carry a token unique to this session (``{prefix}-3f9c1a2b-moves``):
        whoever binds to them by source id (a recorder, a remote decoder, a comeback after a
        loss) can never be handed another session's or a spoofer's outlet of the same name.
        """
        return cls(
            moves=streams.moves(),
            agent=streams.agent(),
            labels=streams.labels(),
            errp=streams.errp(),
            source_id=f"{streams.prefix}-{uuid.uuid4().hex[:8]}",
        )

    def outlets(self, *, labels: bool = True, errp: bool = True) -> list[Outlet]:
        """The outlets there are (without the labels / ErrP ones when not wanted)."""
        chosen = [self._moves, self._agent]
        chosen += [self._labels] if labels else []
        chosen += [self._errp] if errp else []
        return [o for o in chosen if o is not None]

    def publish_move(self, marker: MoveMarker, timestamp: float) -> None:
        self._moves.push_sample([format_move(marker)], timestamp)

    def publish_marker(self, text: str, timestamp: float) -> None:
        """Any other marker on the moves stream (a placement, a break: never decoded)."""
        self._moves.push_sample([text], timestamp)

    def publish_label(self, text: str, timestamp: float) -> None:
        if self._labels is not None:
            self._labels.push_sample([text], timestamp)

    def publish_decision(self, move_id: int, p_error: float | None, timestamp: float) -> None:
        if self._errp is not None:
            p = math.nan if p_error is None else float(p_error)
            self._errp.push_sample([float(move_id), p], timestamp)

    def publish_event(self, event: dict[str, Any], timestamp: float) -> None:
        if self._agent is not None:
            text = json.dumps(to_jsonable(event), separators=(",", ":"), default=str)
            self._agent.push_sample([text], timestamp)

    def wait_for_consumers(self, timeout: float) -> bool:
        """Wait until something (an external decoder or subject) listens to the moves."""
        return self._moves.wait_for_consumers(timeout)

    def close(self) -> None:
        """Take the outlets off the network now (not whenever the last reference goes)."""
        self._moves = self._agent = self._labels = self._errp = None  # type: ignore[assignment]
