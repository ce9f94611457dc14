"""Building and reading LSL stream descriptions the way LabRecorder and pyxdf expect.

Channel metadata lives in ``desc/channels/channel/{label,unit,type}`` (the XDF "channel
format" convention); :func:`channel_labels` reads it back from a resolved stream.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import pylsl

from app.errors import UserError
from app.streams.markers import ERRP_CHANNELS, ERRP_TYPE, MARKER_TYPE, TRUTH_CHANNELS

#: Seconds an outlet stays up after its last sample when someone listens. liblsl discards
#: what an inlet buffered once the stream is lost, so an outlet that vanished right after its
#: last push would cost a recorder pulling every 20 ms its last chunk.
OUTLET_LINGER = 0.1


#: Seconds :func:`resolve` keeps listening after the first answer, for a duplicate.
DUPLICATE_WAIT = 0.25  # TTL-0 multicast: every outlet answers the first query at once


def close_outlets(outlets: Iterable[Any]) -> None:
    """Let listeners pull the last samples, then let the outlets go (the caller drops them)."""
    live = [o for o in outlets if o is not None]
    if any(o.have_consumers() for o in live):
        time.sleep(OUTLET_LINGER)


def stream_info(
    name: str,
    stype: str,
    ch_names: Sequence[str],
    sfreq: float,
    source_id: str,
    *,
    channel_format: str = "float32",
    units: str | Sequence[str] = "microvolts",
    ch_types: str | Sequence[str] | None = None,
    manufacturer: str = "errp-irl",
    model: str | None = None,
) -> pylsl.StreamInfo:
    """A numeric stream's :class:`pylsl.StreamInfo` with per-channel label/unit/type.

    Parameters
    ----------
    name, stype : str
        Stream name and content type (``"EEG"``, ``"ErrP"``...).
    ch_names : sequence of str
        One label per channel.
    sfreq : float
        Nominal rate in Hz (0 for irregular).
    source_id : str
        Unique id; inlets recover a lost stream through it.
    channel_format : str
        pylsl format name (``"float32"``, ``"double64"``...).
    units, ch_types : str or sequence of str
        Per channel or one for all; ``ch_types`` defaults to ``stype``.
    """
    n = len(ch_names)
    units_l = [units] * n if isinstance(units, str) else list(units)
    types = ch_types if ch_types is not None else stype
    types_l = [types] * n if isinstance(types, str) else list(types)
    if len(units_l) != n or len(types_l) != n:
        raise ValueError("units and ch_types need one entry per channel")
    info = pylsl.StreamInfo(name, stype, n, float(sfreq), channel_format, source_id)
    chans = info.desc().append_child("channels")
    for label, unit, kind in zip(ch_names, units_l, types_l, strict=True):
        ch = chans.append_child("channel")
        ch.append_child_value("label", str(label))
        ch.append_child_value("unit", str(unit))
        ch.append_child_value("type", str(kind))
    acq = info.desc().append_child("acquisition")
    acq.append_child_value("manufacturer", manufacturer)
    if model:
        acq.append_child_value("model", model)
    info.desc().append_child_value("manufacturer", manufacturer)
    return info


def marker_info(
    name: str, source_id: str, stype: str = MARKER_TYPE, channels: int = 1
) -> pylsl.StreamInfo:
    """An irregular string stream (markers), as LabRecorder expects.

    With ``channels=2`` it is a truth stream: ``[label, move_id]`` per sample (the label
    first, so readers that take a marker's first channel see ``"error"``/``"correct"``).
    """
    info = pylsl.StreamInfo(name, stype, channels, pylsl.IRREGULAR_RATE, "string", source_id)
    if channels == 2:
        chans = info.desc().append_child("channels")
        for label in TRUTH_CHANNELS:
            chans.append_child("channel").append_child_value("label", label)
    info.desc().append_child_value("manufacturer", "errp-irl")
    return info


def errp_info(name: str, source_id: str) -> pylsl.StreamInfo:
    """A decoder's output stream: ``[move_id, p_error]`` per decoded move, irregular.

    What a session publishes and what a session with ``[decoder] remote = true`` reads from a
    decoder in another process.
    """
    return stream_info(
        name,
        ERRP_TYPE,
        list(ERRP_CHANNELS),
        pylsl.IRREGULAR_RATE,
        source_id,
        channel_format="double64",
        units=["id", "probability"],
    )


#: pylsl channel-format codes and their names (as in the XDF header).
FORMAT_NAMES = {
    pylsl.cf_float32: "float32",
    pylsl.cf_double64: "double64",
    pylsl.cf_string: "string",
    pylsl.cf_int8: "int8",
    pylsl.cf_int16: "int16",
    pylsl.cf_int32: "int32",
    pylsl.cf_int64: "int64",
}


@dataclass(frozen=True, slots=True)
class StreamDescription:
    """What a resolved stream is, as plain data (read once from its full description).

    Units and channel types travel with the data: a consumer (the decoder's unit scaling,
    the recorder, the GUI) reads them here instead of asking LSL again.
    """

    name: str
    type: str
    source_id: str
    sfreq: float
    channel_format: str
    ch_names: tuple[str, ...]
    units: tuple[str, ...]
    ch_types: tuple[str, ...]
    hostname: str = ""

    @classmethod
    def from_info(cls, info: pylsl.StreamInfo) -> StreamDescription:
        """Read a (full) :class:`pylsl.StreamInfo`."""
        return cls(
            name=info.name(),
            type=info.type(),
            source_id=info.source_id(),
            sfreq=float(info.nominal_srate()),
            channel_format=FORMAT_NAMES.get(info.channel_format(), "unknown"),
            ch_names=tuple(channel_labels(info)),
            units=tuple(channel_units(info)),
            ch_types=tuple(channel_types(info)),
            hostname=info.hostname(),
        )

    @property
    def n_channels(self) -> int:
        return len(self.ch_names)

    @property
    def shape(self) -> tuple[int, float, str]:
        """``(channels, nominal rate, format)``: what may not change across a reconnection."""
        return (self.n_channels, self.sfreq, self.channel_format)

    def same_shape(self, other: StreamDescription) -> bool:
        return self.shape == other.shape


def _channel_field(info: pylsl.StreamInfo, key: str) -> list[str]:
    values: list[str] = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty() and len(values) < info.channel_count():
        values.append(ch.child_value(key))
        ch = ch.next_sibling("channel")
    return values


def channel_types(info: pylsl.StreamInfo) -> list[str]:
    """Channel types from a (full) stream description; the stream type where absent."""
    types = [t or info.type() for t in _channel_field(info, "type")]
    return types + [info.type()] * (info.channel_count() - len(types))


def channel_labels(info: pylsl.StreamInfo) -> list[str]:
    """Channel labels from a (full) stream description; ``ch1..chN`` when absent."""
    labels = _channel_field(info, "label")
    if len(labels) != info.channel_count():
        return [f"ch{i + 1}" for i in range(info.channel_count())]
    return [label or f"ch{i + 1}" for i, label in enumerate(labels)]


def channel_units(info: pylsl.StreamInfo) -> list[str]:
    """Channel units from a (full) stream description; ``""`` where absent."""
    units = _channel_field(info, "unit")
    return units + [""] * (info.channel_count() - len(units))


def describe(info: pylsl.StreamInfo) -> str:
    """``name (type, N ch @ R Hz, source_id)`` for messages."""
    rate = "irregular" if info.nominal_srate() == 0 else f"{info.nominal_srate():g} Hz"
    return (
        f"{info.name()!r} ({info.type()}, {info.channel_count()} ch @ {rate}, "
        f"source_id {info.source_id()!r})"
    )


#: XPath 1.0 has no lower-case(): ``translate`` folds the type for a case-blind match.
_LOWER, _UPPER = "abcdefghijklmnopqrstuvwxyz", "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
_FOLD = str.maketrans(_LOWER, _UPPER)


def _clauses(name: str | None, stype: str | None, source_id: str | None) -> list[tuple[str, str]]:
    """The ``(key, value)`` pairs of a query; a quote in a value is refused (no escaping in
    liblsl predicates)."""
    pairs = [
        (key, value)
        for key, value in (("name", name), ("type", stype), ("source_id", source_id))
        if value is not None
    ]
    for key, value in pairs:
        if "'" in value:
            raise UserError(f"stream {key} {value!r} must not contain a quote")
    if not pairs:
        raise UserError("say which stream to use: give a name, a type or a source_id")
    return pairs


def predicate(
    name: str | None = None, stype: str | None = None, source_id: str | None = None
) -> str:
    """The liblsl predicate for any combination of name, type and source_id.

    Names and source ids match exactly; the type matches whatever its case (LabRecorder's
    convention is ``EEG``, MNE-LSL's player announces ``eeg``).
    """
    clauses = []
    for key, value in _clauses(name, stype, source_id):
        if key == "type":
            folded = value.translate(_FOLD)  # ASCII only, as translate() folds it
            clauses.append(f"translate(type,'{_LOWER}','{_UPPER}')='{folded}'")
        else:
            clauses.append(f"{key}='{value}'")
    return " and ".join(clauses)


def query_text(
    name: str | None = None, stype: str | None = None, source_id: str | None = None
) -> str:
    """A query for messages: ``name='x', type='EEG' (any case)``."""
    return ", ".join(
        f"{key}={value!r}" + (" (any case)" if key == "type" else "")
        for key, value in _clauses(name, stype, source_id)
    )


def resolve(
    name: str | None = None,
    stype: str | None = None,
    source_id: str | None = None,
    timeout: float = 5.0,
    not_source_id: str | None = None,
) -> pylsl.StreamInfo:
    """Find one stream by any combination of name, type and source_id.

    ``not_source_id`` leaves out a stream of this process (its own outlet of the name).

    Raises
    ------
    UserError
        When nothing matches within ``timeout`` seconds (listing what is visible) or when
        several streams match (say which, and how to pick one).
    """
    pred = predicate(name, stype, source_id)
    if not_source_id is not None:
        pred = f"({pred}) and source_id!='{not_source_id}'"
    wanted = query_text(name, stype, source_id)
    found = pylsl.resolve_bypred(pred, minimum=1, timeout=timeout)
    if not found:
        visible = pylsl.resolve_streams(wait_time=min(1.0, timeout))
        seen = ", ".join(describe(s) for s in visible[:8]) or "none"
        raise UserError(
            f"no LSL stream with {wanted} found within {timeout:g} s "
            f"(visible streams: {seen}): start the source first or fix the name/type"
        )
    # resolve_bypred returns with the first answer: listen a little longer for a second
    # stream of the same name (a rogue or a forgotten outlet), which must not be ignored
    found += pylsl.resolve_bypred(pred, minimum=len(found) + 1, timeout=DUPLICATE_WAIT)
    # several answers from one source (e.g. several network interfaces) are one stream
    by_uid = {(s.source_id() or s.uid(), s.hostname(), s.name()): s for s in found}
    if len(by_uid) > 1:
        names = ", ".join(describe(s) for s in list(by_uid.values())[:5])
        raise UserError(
            f"{len(by_uid)} LSL streams match {wanted}: {names}; give a source_id to pick one"
        )
    return found[0]
