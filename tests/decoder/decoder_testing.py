"""Helpers of the decoder tests: small XDF files (LabRecorder's layout, through the project's
writer), the markers of a synthetic recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _writer_class():
    # The writer moves to app/recording/ with the app reshaping; accept either home.
    try:
        from app.recording.xdf_writer import XdfWriter
    except ImportError:
        from app.xdf_writer import XdfWriter
    return XdfWriter


def info_xml(name, kind, n_ch, srate, fmt, labels=None, units=None, types=None) -> str:
    """An LSL stream description; per-channel label, unit and type when given."""
    chans = ""
    if labels:
        units = units or ["microvolts"] * len(labels)
        types = types or ["EEG"] * len(labels)
        chans = (
            "<desc><channels>"
            + "".join(
                f"<channel><label>{lab}</label><unit>{u}</unit><type>{t}</type></channel>"
                for lab, u, t in zip(labels, units, types, strict=True)
            )
            + "</channels></desc>"
        )
    return (
        f'<?xml version="1.0"?><info><name>{name}</name><type>{kind}</type>'
        f"<channel_count>{n_ch}</channel_count><nominal_srate>{srate}</nominal_srate>"
        f"<channel_format>{fmt}</channel_format><source_id>{name}-id</source_id>"
        f"<created_at>0</created_at>{chans}</info>"
    )


def write_xdf(
    path: Path,
    data: np.ndarray,
    ts: np.ndarray,
    sfreq: float,
    labels: list[str],
    markers: list[tuple[float, str]],
    units: list[str] | None = None,
    types: list[str] | None = None,
    extra_string_streams: dict[str, list[tuple[float, str]]] | None = None,
    eeg_type: str = "EEG",
) -> Path:
    """One EEG stream (``data`` (n_ch, n) as float64), a ``Markers`` stream, more string streams."""
    writer = _writer_class()(path)
    n_ch, n = data.shape
    writer.add_stream(1, info_xml("cap", eeg_type, n_ch, sfreq, "double64", labels, units, types))
    writer.add_stream(2, info_xml("moves", "Markers", 1, 0, "string"))
    extra = extra_string_streams or {}
    for k, name in enumerate(extra, start=3):
        writer.add_stream(k, info_xml(name, "Misc", 1, 0, "string"))
    for part in np.array_split(np.arange(n), max(1, n // 512)):  # chunks of ~2 s, as LSL
        writer.write_numeric(1, data[:, part].T, ts[part], "double64")
    if markers:
        writer.write_strings(2, [[m] for _, m in markers], [t for t, _ in markers])
    for k, (_name, items) in enumerate(extra.items(), start=3):
        writer.write_strings(k, [[m] for _, m in items], [t for t, _ in items])
    writer.write_footer(1, ts[0], ts[-1], n)
    if markers:
        writer.write_footer(2, markers[0][0], markers[-1][0], len(markers))
    writer.close()
    return path


def markers_of(raw, labels=("error", "correct")) -> list[tuple[int, str]]:
    """``(sample, label)`` of every marker of ``raw`` with one of ``labels``, in time order."""
    from decoder.dataset import marker_samples

    out = []
    for label in labels:
        out += [(int(s), label) for s in marker_samples(raw, label)]
    return sorted(out)
