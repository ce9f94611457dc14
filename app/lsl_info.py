"""Building and reading LSL stream descriptions the way LabRecorder and pyxdf expect.

Channel metadata lives in ``desc/channels/channel/{label,unit,type}`` (the XDF "channel
format" convention); :func:`channel_labels` reads it back from a resolved stream.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence

import pylsl

from app.errors import UserError
from app.markers import MARKER_TYPE

#: Seconds an outlet stays up after its last sample when someone listens. liblsl discards
#: what an inlet buffered once the stream is lost, so an outlet that vanished right after its
#: last push would cost a recorder pulling every 20 ms its last chunk.
OUTLET_LINGER = 0.1


#: Seconds :func:`resolve` keeps listening after the first answer, for a duplicate.
DUPLICATE_WAIT = 1.0  # liblsl answers in waves ~0.5 s apart


def close_outlets(outlets: Iterable[pylsl.StreamOutlet | None]) -> None:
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


def marker_info(name: str, source_id: str, stype: str = MARKER_TYPE) -> pylsl.StreamInfo:
    """A one-channel irregular string stream (markers), as LabRecorder expects."""
    info = pylsl.StreamInfo(name, stype, 1, pylsl.IRREGULAR_RATE, "string", source_id)
    info.desc().append_child_value("manufacturer", "errp-irl")
    return info


def channel_labels(info: pylsl.StreamInfo) -> list[str]:
    """Channel labels from a (full) stream description; ``ch1..chN`` when absent."""
    labels: list[str] = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty() and len(labels) < info.channel_count():
        labels.append(ch.child_value("label") or f"ch{len(labels) + 1}")
        ch = ch.next_sibling("channel")
    if len(labels) != info.channel_count():
        labels = [f"ch{i + 1}" for i in range(info.channel_count())]
    return labels


def channel_units(info: pylsl.StreamInfo) -> list[str]:
    """Channel units from a (full) stream description; ``""`` where absent."""
    units: list[str] = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty() and len(units) < info.channel_count():
        units.append(ch.child_value("unit"))
        ch = ch.next_sibling("channel")
    units += [""] * (info.channel_count() - len(units))
    return units


def describe(info: pylsl.StreamInfo) -> str:
    """``name (type, N ch @ R Hz, source_id)`` for messages."""
    rate = "irregular" if info.nominal_srate() == 0 else f"{info.nominal_srate():g} Hz"
    return (
        f"{info.name()!r} ({info.type()}, {info.channel_count()} ch @ {rate}, "
        f"source_id {info.source_id()!r})"
    )


def resolve(
    name: str | None = None,
    stype: str | None = None,
    source_id: str | None = None,
    timeout: float = 5.0,
) -> pylsl.StreamInfo:
    """Find one stream by any combination of name, type and source_id.

    Raises
    ------
    UserError
        When nothing matches within ``timeout`` seconds (listing what is visible) or when
        several streams match (say which, and how to pick one).
    """
    clauses = []
    for key, value in (("name", name), ("type", stype), ("source_id", source_id)):
        if value is not None:
            if "'" in value:
                raise UserError(f"stream {key} {value!r} must not contain a quote")
            clauses.append(f"{key}='{value}'")
    if not clauses:
        raise UserError("say which stream to use: give a name, a type or a source_id")
    predicate = " and ".join(clauses)
    found = pylsl.resolve_bypred(predicate, minimum=1, timeout=timeout)
    if not found:
        visible = pylsl.resolve_streams(wait_time=min(1.0, timeout))
        seen = ", ".join(describe(s) for s in visible[:8]) or "none"
        raise UserError(
            f"no LSL stream with {predicate.replace(' and ', ', ')} found within {timeout:g} s "
            f"(visible streams: {seen}): start the source first or fix the name/type"
        )
    # resolve_bypred returns with the first answer: listen a little longer for a second
    # stream of the same name (a rogue or a forgotten outlet), which must not be ignored
    found += pylsl.resolve_bypred(predicate, minimum=len(found) + 1, timeout=DUPLICATE_WAIT)
    # several answers from one source (e.g. several network interfaces) are one stream
    by_uid = {(s.source_id() or s.uid(), s.hostname(), s.name()): s for s in found}
    if len(by_uid) > 1:
        names = ", ".join(describe(s) for s in list(by_uid.values())[:5])
        raise UserError(
            f"{len(by_uid)} LSL streams match {predicate.replace(' and ', ', ')}: {names}; "
            "give a source_id to pick one"
        )
    return found[0]
