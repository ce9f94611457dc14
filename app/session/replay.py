"""Offline replay of a recorded session through the same :class:`~app.session.loop.SessionLoop`.

The recording (XDF written by the session's recorder) holds the EEG, the move markers, the
decoder's online output (``ErrP`` stream: ``[move_id, p_error]``) and the agent events. The
replay drives a session loop from the file: the EEG source releases the recorded samples up
to each step's time, starting at the first sample the online decoder saw (the
``decoder-start`` agent event); :class:`RecordedMoves` shows each recorded marker at its
recorded time; a fresh in-process decoder decides. It is the online code path, run again,
and reports every move whose decision differs.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from app.errors import UserError
from app.recording.session_file import load_session_recording
from app.session.loop import SessionLoop
from app.session.state import Ending, Mode
from app.session.summary import SessionSummary
from app.streams.markers import MoveMarker
from decoder.jsonio import write_json
from decoder.reasons import Undecodable


class RecordedEEG:
    """EEG source over recorded samples: each read releases those stamped up to ``now``."""

    def __init__(self, data: np.ndarray, times: np.ndarray, name: str, ch_names, sfreq) -> None:
        self.data, self.times = data, times
        self.name, self.ch_names, self.sfreq = name, list(ch_names), float(sfreq)
        self.units: list[str] | None = None  # the session file's samples are in microvolts
        self._next = 0

    def read(self, now: float) -> tuple[np.ndarray, np.ndarray]:
        stop = int(np.searchsorted(self.times, now, side="right"))
        start, self._next = self._next, max(self._next, stop)
        return self.data[:, start : self._next], self.times[start : self._next]

    @property
    def exhausted(self) -> bool:
        return self._next >= self.times.size

    #: A recording holds what it holds: released up to each step, never stalled.
    flowing = True
    state = "recorded"


class RecordedMoves:
    """Stands in for the session core in a replay: the recorded moves, at their times."""

    def __init__(self, markers: list[tuple[float, int]]) -> None:
        self.markers = list(markers)
        self.decided: dict[int, float | None] = {}
        self.reasons: dict[int, str | None] = {}
        self._shown = 0
        self._send = None

    def bind(self, send_move, send_label=None) -> None:
        self._send = send_move

    def start(self, now: float) -> None:
        return None

    def tick(self, now: float) -> None:
        while self._shown < len(self.markers) and self.markers[self._shown][0] <= now:
            t, move_id = self.markers[self._shown]
            self._send(MoveMarker(move_id, 0, 0, 0, 0, "replay"), t)
            self._shown += 1

    def deliver(self, move_id: int, p_error, arrival: float, reason=None) -> bool:
        self.decided[int(move_id)] = p_error
        self.reasons[int(move_id)] = reason
        return True

    def set_stream_state(self, now: float, ok: bool, message: str = "") -> None:
        return None

    def add_truth(self, move_id: int, is_error: bool) -> None:
        return None

    def next_event_time(self) -> float:
        return math.inf

    def pending_window_ends(self) -> list[float]:
        return []  # the replay steps on every chunk: no event to wait for

    @property
    def finished(self) -> bool:
        return self._shown >= len(self.markers)

    def abort(self, now: float, reason: str) -> None:
        return None


def replay_session(
    path: str | Path,
    model: Any,
    *,
    eeg_stream: str | None = None,
    chunk: int = 32,
    tolerance: float = 1e-3,
    out: Path | None = None,
) -> dict[str, Any]:
    """Decode a recorded session again and compare with its online decisions.

    Parameters
    ----------
    path : path
        Session recording (XDF).
    model : decoder.model.ErrPModel or path
        The model the session ran with (a model file is loaded once the recording is known to
        be a session's, so a wrong file is named before a wrong model).
    eeg_stream : str, optional
        Name of the EEG stream when the file holds several.
    chunk : int
        Samples per pushed chunk (the output does not depend on it: causal chain).
    tolerance : float
        ``|p_replay - p_online|`` above which a decision counts as different.
    out : Path, optional
        Write the report there as JSON.

    Returns
    -------
    report : dict
        ``moves``, ``compared``, ``max_abs_difference``, ``median_abs_difference``,
        ``different`` (moves beyond ``tolerance``: id, online, replay),
        ``threshold_disagreements`` (ids called differently at the model's threshold),
        ``only_online`` / ``only_replay`` (decoded in one run, undecodable in the other).
    """
    from app.session.decoding import InProcessDecoder

    rec = load_session_recording(path, eeg_stream)
    if isinstance(model, (str, Path)):
        from decoder.persistence import load_model

        model = load_model(model)
    eeg = rec["eeg"]
    if abs(eeg["sfreq"] - float(model.sfreq)) > 1e-6:
        raise UserError(
            f"the recording's EEG runs at {eeg['sfreq']:g} Hz, the model at {model.sfreq:g} Hz: "
            "replay with the model the session used"
        )
    times = eeg["times"]
    start = 0
    if rec["decoder_start"] is not None:
        start = int(np.argmin(np.abs(times - rec["decoder_start"])))
    source = RecordedEEG(
        eeg["data"][:, start:], times[start:], eeg["name"], eeg["ch_names"], eeg["sfreq"]
    )
    moves = RecordedMoves(rec["markers"])
    decoder = InProcessDecoder(
        model, eeg["ch_names"], eeg["sfreq"], stream=eeg["name"], decision_timeout=math.inf
    )
    loop = SessionLoop(moves, eeg=source, decisions=decoder)
    # Step at the end of each chunk, as the online loop stepped on each arriving chunk
    # (the decisions do not depend on the chunking: causal chain).
    for i in range(chunk - 1, source.times.size + chunk - 1, chunk):
        loop.step(float(source.times[min(i, source.times.size - 1)]))
    loop.step(math.inf)  # markers after the last sample
    replayed, reasons = moves.decided, moves.reasons
    for _t, move_id in rec["markers"]:
        if move_id not in replayed:  # its window never got covered
            replayed[move_id], reasons[move_id] = None, Undecodable.END_OF_RECORDING

    online = rec["online"]
    both = sorted(m for m in online if online[m] is not None and replayed.get(m) is not None)
    diffs = {m: abs(float(replayed[m]) - float(online[m])) for m in both}
    thr = float(model.threshold)
    report = {
        "recording": str(path),
        "moves": len(rec["markers"]),
        "online_decisions": len(online),
        "compared": len(both),
        "max_abs_difference": max(diffs.values()) if diffs else None,
        "median_abs_difference": float(np.median(list(diffs.values()))) if diffs else None,
        "tolerance": tolerance,
        "different": [
            {"move": m, "online": online[m], "replay": replayed[m]}
            for m in both
            if diffs[m] > tolerance
        ],
        "threshold_disagreements": [
            m for m in both if (float(online[m]) >= thr) != (float(replayed[m]) >= thr)
        ],
        "only_online": [m for m in online if online[m] is not None and replayed.get(m) is None],
        "only_replay": [
            {"move": m, "reason_online": "undecodable"}
            for m in replayed
            if replayed[m] is not None and m in online and online[m] is None
        ],
        "replay_undecodable": {str(m): reasons[m] for m in replayed if replayed[m] is None},
        "started_at_decoder_start": rec["decoder_start"] is not None,
    }
    # The replay as a session summary too (the keys every mode writes).
    undecoded = [m for m in replayed if replayed[m] is None]
    summary = SessionSummary(
        mode=Mode.REPLAY,
        ending=Ending.REPLAYED,
        message=f"replayed {len(rec['markers'])} moves of {path}",
        moves=len(rec["markers"]),
        decoded_moves=len(replayed) - len(undecoded),
        undecoded_moves=len(undecoded),
        undecoded_reasons=dict(Counter(str(reasons[m]) for m in undecoded)),
        threshold=thr,
        recording=str(path),
    )
    report["summary"] = summary.to_dict()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_json(report, out)
    return report
