"""One reader of XDF session files: every stream with its metadata, and a session's parts.

:func:`read_xdf_streams` reads every stream of an XDF file (the player replays them);
:func:`load_session_recording` picks what a replay of the decoder needs from a session's
recording: the EEG, the move markers (with ids), the decoder's online output and where the
online decoder started.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.errors import UserError
from app.streams.markers import EEG_TYPE, ERRP_TYPE, parse_move, read_errp_samples
from decoder.session_streams import own_streams

_FORMATS = ("float32", "double64", "int8", "int16", "int32", "int64", "string")


@dataclass
class ReplayStream:
    """One stream of a recording, ready to be replayed.

    Attributes
    ----------
    timestamps : ndarray, shape (n_samples,)
        Recording times in seconds (any origin).
    data : ndarray, shape (n_samples, n_channels), or list of list of str
        Samples; a list of string samples for string streams.
    """

    name: str
    type: str
    ch_names: list[str]
    units: list[str]
    ch_types: list[str]
    sfreq: float
    channel_format: str
    source_id: str
    timestamps: np.ndarray
    data: np.ndarray | list[list[str]]
    hostname: str = ""
    clock_offsets: np.ndarray | None = None  # offsets measured while recording (seconds)

    @property
    def n_samples(self) -> int:
        """Samples in the stream."""
        return len(self.timestamps)


def _field(d: dict, key: str, default: str = "") -> str:
    v = d.get(key)
    if isinstance(v, list) and v and isinstance(v[0], str):
        return v[0]
    return default


#: Highest nominal rate a stream of a recording may declare (Hz).
MAX_NOMINAL_RATE = 1e6


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _xdf_channels(info: dict, n: int, stype: str) -> tuple[list[str], list[str], list[str]]:
    labels, units, types = [], [], []
    try:
        chans = info["desc"][0]["channels"][0]["channel"]
    except (KeyError, IndexError, TypeError):
        chans = []
    for i in range(n):
        ch = chans[i] if i < len(chans) and isinstance(chans[i], dict) else {}
        labels.append(_field(ch, "label") or f"ch{i + 1}")
        units.append(_field(ch, "unit"))
        types.append(_field(ch, "type") or stype)
    return labels, units, types


def read_xdf_streams(
    path: Path, *, dejitter: bool = True, synchronize: bool = True
) -> tuple[list[ReplayStream], list[str]]:
    """Every stream of an XDF file that holds samples, and the names of the empty ones.

    ``synchronize`` applies the recorded clock offsets (pyxdf's fit), ``dejitter`` smooths
    regular streams' stamps; both off keep each timestamp as sent.
    """
    import pyxdf

    with path.open("rb") as f:
        if f.read(4) != b"XDF:":
            raise UserError(f"{path.name} is not an XDF file (no XDF: header)")
    # pyxdf logs damage with tracebacks on stderr (logger.exception); the user gets one line
    log = logging.getLogger("pyxdf.pyxdf")
    was_disabled, log.disabled = log.disabled, True
    try:
        raw_streams, header = pyxdf.load_xdf(
            str(path), synchronize_clocks=synchronize, dejitter_timestamps=dejitter
        )
        raw_streams = own_streams(raw_streams, header)  # a session file: its own streams
    except Exception as exc:  # pyxdf raises many types on damaged files
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise UserError(f"cannot read {path.name} as XDF: {first}") from None
    finally:
        log.disabled = was_disabled
    out, empty = [], []
    for s in raw_streams:
        info = s["info"]
        name = _field(info, "name", "unnamed")
        ts = np.asarray(s["time_stamps"], dtype=np.float64)
        if ts.size == 0:
            empty.append(name)
            continue
        fmt = _field(info, "channel_format", "float32")
        if fmt not in _FORMATS:
            raise UserError(f"{path.name}: stream {name!r} has unknown channel format {fmt!r}")
        stype = _field(info, "type")
        sfreq = _number(_field(info, "nominal_srate", "0"))
        if not (math.isfinite(sfreq) and 0 <= sfreq <= MAX_NOMINAL_RATE):
            raise UserError(
                f"{path.name}: stream {name!r} declares {_field(info, 'nominal_srate')} Hz, not a "
                f"sampling rate (0 for irregular, up to {MAX_NOMINAL_RATE:g} Hz)"
            )
        n_ch = int(_field(info, "channel_count", "1"))
        labels, units, types = _xdf_channels(info, n_ch, stype)
        if fmt == "string":
            data: np.ndarray | list[list[str]] = [
                [str(v) for v in sample] for sample in s["time_series"]
            ]
        else:
            data = np.asarray(s["time_series"]).reshape(len(ts), n_ch)
        out.append(
            ReplayStream(
                name=name,
                type=stype,
                ch_names=labels,
                units=units,
                ch_types=types,
                sfreq=sfreq,
                channel_format=fmt,
                source_id=_field(info, "source_id"),
                timestamps=ts,
                data=data,
                hostname=_field(info, "hostname"),
                clock_offsets=np.asarray(s.get("clock_values", []), dtype=np.float64),
            )
        )
    return out, empty


def _decoder_start(text: str, known: float | None) -> float | None:
    """The first EEG timestamp a ``decoder-start`` event names (``known`` if unusable)."""
    try:
        first = float(json.loads(text)["first_sample"])
    except (ValueError, TypeError, KeyError, RecursionError):
        return known
    return first if math.isfinite(first) else known


def load_session_recording(path: str | Path, eeg_stream: str | None = None) -> dict[str, Any]:
    """The streams of a session recording a replay needs.

    Returns a dict with ``eeg`` (data ``(n_channels, n)`` µV, ``times``, ``ch_names``,
    ``sfreq``, ``name``), ``markers`` (``[(time, move_id)]``), ``online`` (move id →
    P(error) or ``None``) and ``decoder_start`` (first EEG timestamp the online decoder saw,
    or ``None``). A file without move markers in a ``*-moves`` stream is no session
    recording: a :class:`UserError` naming the marker streams it holds.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"recording not found: {path}")
    # The stamps the online decoder saw: as sent, in the session's clock. The session's own
    # streams and a same-host EEG source share that clock; an EEG stream from another host
    # is moved by its median recorded offset (what the online receiver's clock sync does).
    streams, _ = read_xdf_streams(path, dejitter=False, synchronize=False)
    session_hosts = {s.hostname for s in streams if s.name.endswith("-moves")}
    for s in streams:
        moved = session_hosts and s.hostname not in session_hosts
        if moved and s.clock_offsets is not None and s.clock_offsets.size:
            s.timestamps = s.timestamps + float(np.median(s.clock_offsets))
    moves = [
        (float(t), move.move_id)
        for s in streams
        if s.channel_format == "string" and s.name.endswith("-moves")
        for (text, *_), t in zip(s.data, s.timestamps, strict=True)
        if (move := parse_move(text)) is not None
    ]
    if not moves:
        found = [f"{s.name!r} ({s.type})" for s in streams if s.channel_format == "string"]
        raise UserError(
            f"{path.name} holds no errp-irl move markers (marker streams: "
            f"{', '.join(found) or 'none'}): replay the recording.xdf of a session that made "
            "moves, or stream any XDF with `errp-irl replay FILE`"
        )
    eegs = [s for s in streams if s.type.upper() == EEG_TYPE and eeg_stream in (None, s.name)]
    if len(eegs) != 1:
        names = [s.name for s in eegs]
        raise UserError(
            f"{path.name} holds {len(eegs)} EEG streams {names}: pick one with --eeg-stream NAME"
        )
    eeg = eegs[0]
    online: dict[int, float | None] = {}
    decoder_start = None
    for s in streams:
        if s is eeg:
            continue
        if s.type == ERRP_TYPE:
            try:
                online.update(read_errp_samples(s.data, s.name))
            except ValueError as exc:
                raise UserError(f"{path.name}: {exc}") from None
        elif s.channel_format == "string":
            for text, *_ in s.data:
                if text.startswith("{") and '"decoder-start"' in text:
                    decoder_start = _decoder_start(text, decoder_start)
    return {
        "eeg": {
            "data": np.asarray(eeg.data, dtype=np.float64).T,
            "times": eeg.timestamps,
            "ch_names": eeg.ch_names,
            "sfreq": eeg.sfreq,
            "name": eeg.name,
        },
        "markers": sorted(moves),
        "online": online,
        "decoder_start": decoder_start,
    }
