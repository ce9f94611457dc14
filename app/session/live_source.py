"""The live ErrP source: :class:`agent.errp_source.ErrPSource` over LSL.

A move goes out as a JSON marker on the ``{prefix}-moves`` stream (type ``Markers``); the
decoder, wherever it runs, answers with ``[move_id, p_error]`` on the ``{prefix}-errp``
stream (type ``ErrP``). Decisions are matched to moves by id, never by arrival order, and
each is stamped with the timeline time it reached the agent.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import Any

import pylsl

from agent.errp_source import Move
from agent.gridworld import GridWorld
from app.clock import StreamClock
from app.errors import UserError
from app.markers import ERRP_TYPE, MARKER_TYPE, MoveMarker, format_move


@dataclass(frozen=True, slots=True)
class ReceivedDecision:
    """A decision as it reached the agent (``arrival`` on the session timeline)."""

    move_id: int
    p_error: float | None
    arrival: float
    sent: float


def marker_outlet(name: str, source_id: str) -> pylsl.StreamOutlet:
    """A string marker outlet (irregular rate, one channel), as LabRecorder expects."""
    info = pylsl.StreamInfo(name, MARKER_TYPE, 1, pylsl.IRREGULAR_RATE, "string", source_id)
    info.desc().append_child_value("manufacturer", "errp-irl")
    return pylsl.StreamOutlet(info)


def errp_outlet(name: str, source_id: str) -> pylsl.StreamOutlet:
    """The decoder's ``ErrP`` outlet: float64 ``[move_id, p_error]`` per decoded move."""
    info = pylsl.StreamInfo(name, ERRP_TYPE, 2, pylsl.IRREGULAR_RATE, "double64", source_id)
    chans = info.desc().append_child("channels")
    for label, unit in (("move_id", "id"), ("p_error", "probability")):
        ch = chans.append_child("channel")
        ch.append_child_value("label", label)
        ch.append_child_value("unit", unit)
        ch.append_child_value("type", "ErrP")
    info.desc().append_child_value("manufacturer", "errp-irl")
    return pylsl.StreamOutlet(info)


class SyncedInlet:
    """An inlet whose timestamps are mapped to this machine's clock by a fixed offset.

    The offset is measured once when the inlet is opened (during set-up). liblsl's own
    ``proc_clocksync`` measures it lazily inside the first ``pull`` instead, which blocks
    that pull for ~0.6 s — the session's first decisions would wait for it. Over one session
    the offset between two machines' monotonic clocks drifts by far less than a sample.
    """

    def __init__(self, info: pylsl.StreamInfo, timeout: float) -> None:
        self.inlet = pylsl.StreamInlet(info, max_buflen=60)
        self.inlet.open_stream(timeout=timeout)
        try:
            self.offset = float(self.inlet.time_correction(timeout=timeout))
        except pylsl.util.TimeoutError:
            self.offset = 0.0  # same host: the clocks are the same

    def pull_sample(self, timeout: float) -> tuple[list | None, float]:
        sample, ts = self.inlet.pull_sample(timeout=timeout)
        return sample, (ts + self.offset if sample is not None else 0.0)

    def pull_chunk(self) -> tuple[list, list[float]]:
        """Everything available now (never waits)."""
        values, stamps = self.inlet.pull_chunk(timeout=0.0)
        return values, [t + self.offset for t in stamps]

    def close(self) -> None:
        self.inlet.close_stream()


def resolve_one(name: str, stype: str, timeout: float) -> pylsl.StreamInfo:
    """Resolve exactly the stream called ``name`` of type ``stype`` or fail with one line."""
    candidates = pylsl.resolve_byprop("name", name, minimum=1, timeout=timeout)
    found = [s for s in candidates if s.type() == stype]
    if not found:
        raise UserError(
            f"no LSL stream named {name!r} of type {stype} found within {timeout:g} s: start it "
            "or fix the stream name in the config"
        )
    return found[0]


class LiveErrPSource:
    """Sends moves as markers and receives decoded P(error) from the ``ErrP`` stream.

    Parameters
    ----------
    clock : StreamClock
        Session timeline: markers are stamped with it and arrivals measured on it.
    world : GridWorld
        To put cell coordinates into the markers.
    moves_stream : str
        Name of the marker outlet this source creates.
    errp_stream : str
        Name of the ``ErrP`` stream to listen to (resolved by :meth:`connect`).
    source_id : str
        Prefix of the outlets' LSL ``source_id``.
    decision_timeout : float
        Timeline seconds :meth:`p_error` waits for a decision after sending a marker.
    """

    def __init__(
        self,
        clock: StreamClock,
        world: GridWorld,
        *,
        moves_stream: str = "errp-irl-moves",
        errp_stream: str = "errp-irl-errp",
        agent_stream: str | None = "errp-irl-agent",
        labels_stream: str | None = "errp-irl-labels",
        source_id: str = "errp-irl",
        decision_timeout: float = 2.0,
        phase: str = "online",
    ) -> None:
        self.clock = clock
        self.world = world
        self.errp_stream = errp_stream
        self.decision_timeout = float(decision_timeout)
        self.phase = phase
        self._moves = marker_outlet(moves_stream, f"{source_id}-moves")
        self._agent = (
            marker_outlet(agent_stream, f"{source_id}-agent") if agent_stream is not None else None
        )
        self._labels = (
            marker_outlet(labels_stream, f"{source_id}-labels")
            if labels_stream is not None
            else None
        )
        self._inlet: SyncedInlet | None = None
        self._sent: dict[int, float] = {}
        self._early: dict[int, ReceivedDecision] = {}

    def connect(self, timeout: float = 10.0) -> None:
        """Resolve and open the ``ErrP`` stream (call once the decoder's outlet exists)."""
        info = resolve_one(self.errp_stream, ERRP_TYPE, timeout)
        self._inlet = SyncedInlet(info, timeout)

    def wait_for_consumers(self, timeout: float) -> bool:
        """Wait until something (the decoder) listens to the moves stream."""
        return bool(self._moves.wait_for_consumers(timeout))

    # -- sending -----------------------------------------------------------------------------
    def send(self, marker: MoveMarker) -> float:
        """Send a move marker stamped now; return the stamp (timeline seconds)."""
        t = self.clock.now()
        self._moves.push_sample([format_move(marker)], t)
        self._sent[marker.move_id] = t
        return t

    def publish_marker(self, text: str, timestamp: float) -> None:
        """Push ``text`` on the moves stream at ``timestamp`` (a participant frame's time)."""
        self._moves.push_sample([text], timestamp)

    def send_label(self, text: str, timestamp: float) -> None:
        """Publish a scripted move's class label, stamped like its move marker."""
        if self._labels is not None:
            self._labels.push_sample([text], timestamp)

    def publish_event(self, event: dict[str, Any]) -> None:
        """Publish an agent event (IRL iteration, session state) on the agent stream."""
        if self._agent is not None:
            self._agent.push_sample(
                [json.dumps(event, separators=(",", ":"), default=str)], self.clock.now()
            )

    # -- receiving ---------------------------------------------------------------------------
    def wait(self, timeout: float) -> list[ReceivedDecision]:
        """Block up to ``timeout`` wall seconds for decisions; return those that came.

        The first sample is waited for with ``pull_sample`` (woken by its arrival, not
        polled), so a decision reaches the agent as soon as LSL delivers it.
        """
        if self._inlet is None:  # no decoder (a first calibration block): just wait
            time.sleep(max(0.0, timeout))
            return []
        out: list[ReceivedDecision] = []
        sample, ts = self._inlet.pull_sample(timeout=max(0.0, timeout))
        while sample is not None:
            arrival = self.clock.now()
            move_id = round(sample[0])
            p = float(sample[1])
            out.append(
                ReceivedDecision(move_id, p if math.isfinite(p) else None, arrival, float(ts))
            )
            sample, ts = self._inlet.pull_sample(timeout=0.0)
        return out

    def p_error(self, move: Move) -> float | None:
        """ErrP-source interface: show ``move``, wait for its decoded P(error).

        Returns ``None`` when the decoder reports the move undecodable or no decision comes
        within ``decision_timeout`` timeline seconds.
        """
        if move.move_id not in self._sent:
            x, y = self.world.coords(move.state)
            self.send(MoveMarker(move.move_id, move.state, move.action, x, y, self.phase))
        deadline = self._sent[move.move_id] + self.decision_timeout
        while move.move_id not in self._early:
            left = deadline - self.clock.now()
            if left <= 0:
                return None
            for d in self.wait(self.clock.to_wall_seconds(min(left, 0.5))):
                self._early[d.move_id] = d
        return self._early.pop(move.move_id).p_error

    def disconnect(self) -> None:
        """Close the ErrP inlet (a new decoder's outlet is resolved by :meth:`connect`)."""
        if self._inlet is not None:
            self._inlet.close()
            self._inlet = None
