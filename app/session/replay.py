"""Offline replay of a recorded session through the same decoder, against its online decisions.

The recording (XDF written by the session's recorder) holds the EEG, the move markers, the
decoder's online output (``ErrP`` stream: ``[move_id, p_error]``) and the agent events. The
replay feeds the EEG in small chunks to a fresh :class:`decoder.online.OnlineDecoder`,
starting at the first sample the online decoder saw (the ``decoder-start`` agent event), with
the markers at their recorded times — the causal chain that ran live, run again — and reports
every move whose decision differs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from app.errors import UserError
from app.markers import ERRP_TYPE, parse_move


def _field(info: dict, key: str) -> str:
    value = info.get(key, [""])
    return value[0] if isinstance(value, list) and value else str(value or "")


def _labels(stream: dict) -> list[str]:
    try:
        chans = stream["info"]["desc"][0]["channels"][0]["channel"]
        return [c["label"][0] for c in chans]
    except (KeyError, IndexError, TypeError):
        n = int(_field(stream["info"], "channel_count") or 0)
        return [f"ch{i + 1}" for i in range(n)]


def load_session_recording(path: str | Path, eeg_stream: str | None = None) -> dict[str, Any]:
    """The streams of a session recording a replay needs.

    Returns a dict with ``eeg`` (data ``(n_channels, n)`` µV, ``times``, ``ch_names``,
    ``sfreq``, ``name``), ``markers`` (``[(time, move_id)]``), ``online`` (move id →
    P(error) or ``None``) and ``decoder_start`` (first EEG timestamp the online decoder saw,
    or ``None``).
    """
    import pyxdf

    path = Path(path)
    if not path.is_file():
        raise UserError(f"recording not found: {path}")
    try:
        streams, _ = pyxdf.load_xdf(str(path), synchronize_clocks=True, dejitter_timestamps=False)
    except Exception as exc:  # pyxdf raises many types for a damaged file
        raise UserError(
            f"cannot read {path.name} as XDF ({exc}): is it a session recording?"
        ) from None
    eegs = [
        s
        for s in streams
        if _field(s["info"], "type") == "EEG"
        and (eeg_stream is None or _field(s["info"], "name") == eeg_stream)
    ]
    if len(eegs) != 1:
        names = [_field(s["info"], "name") for s in eegs]
        raise UserError(
            f"{path.name} holds {len(eegs)} EEG streams {names}: pick one with --eeg-stream NAME"
        )
    eeg = eegs[0]
    markers: list[tuple[float, int]] = []
    online: dict[int, float | None] = {}
    decoder_start = None
    for s in streams:
        if s is eeg or len(s["time_stamps"]) == 0:
            continue
        kind = _field(s["info"], "type")
        if kind == ERRP_TYPE:
            for (move_id, p), _t in zip(s["time_series"], s["time_stamps"], strict=True):
                online[round(move_id)] = None if math.isnan(p) else float(p)
        elif _field(s["info"], "channel_format") == "string":
            for (text,), t in zip(s["time_series"], s["time_stamps"], strict=True):
                move = parse_move(text)
                if move is not None and _field(s["info"], "name").endswith("-moves"):
                    markers.append((float(t), move.move_id))
                elif text.startswith("{") and '"decoder-start"' in text:
                    decoder_start = float(json.loads(text)["first_sample"])
    series = np.asarray(eeg["time_series"], dtype=np.float64).T
    return {
        "eeg": {
            "data": series,
            "times": np.asarray(eeg["time_stamps"], dtype=np.float64),
            "ch_names": _labels(eeg),
            "sfreq": float(_field(eeg["info"], "nominal_srate")),
            "name": _field(eeg["info"], "name"),
        },
        "markers": sorted(markers),
        "online": online,
        "decoder_start": decoder_start,
    }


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
    model : decoder.model.ErrPModel
        The model the session ran with.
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
    from app.session.decoding import channel_index
    from decoder.online import OnlineDecoder

    rec = load_session_recording(path, eeg_stream)
    eeg = rec["eeg"]
    if abs(eeg["sfreq"] - float(model.sfreq)) > 1e-6:
        raise UserError(
            f"the recording's EEG runs at {eeg['sfreq']:g} Hz, the model at {model.sfreq:g} Hz: "
            "replay with the model the session used"
        )
    rows = channel_index(list(model.ch_names), eeg["ch_names"], eeg["name"])
    data, times = eeg["data"][rows], eeg["times"]
    start = 0
    if rec["decoder_start"] is not None:
        start = int(np.argmin(np.abs(times - rec["decoder_start"])))
    decoder = OnlineDecoder(model)
    markers = list(rec["markers"])
    k = 0
    replayed: dict[int, float | None] = {}
    reasons: dict[int, str | None] = {}
    for i in range(start, times.size, chunk):
        decoder.push(data[:, i : i + chunk], times[i : i + chunk])
        # Markers join as the replay reaches them, as they did live (and so that each poll
        # looks at a handful of pending moves, not all of them).
        end = times[min(i + chunk, times.size) - 1]
        while k < len(markers) and markers[k][0] <= end:
            decoder.add_marker(markers[k][1], markers[k][0])
            k += 1
        for d in decoder.poll():
            replayed[d.move_id] = d.p_error
            reasons[d.move_id] = d.reason
    for t, move_id in markers[k:]:
        decoder.add_marker(move_id, t)
    for d in decoder.poll() + decoder.expire(math.inf, 0.0):
        replayed[d.move_id] = None
        reasons[d.move_id] = d.reason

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
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=2) + "\n")
    return report
