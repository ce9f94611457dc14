"""Read recordings into MNE ``Raw`` objects with their markers as annotations.

Supported: XDF (LabRecorder, via pyxdf), FIF, EDF/BDF/GDF, BrainVision, EEGLAB (via
``mne.io.read_raw``) and the muselsl / eeg-notebooks CSV
(``timestamps, TP9, AF7, AF8, TP10, Right AUX, Marker``). Every reader returns a preloaded
``Raw`` in volts whose annotations hold the markers; descriptions are the marker strings
(numbers become ``"1"``, ``"2"``...), so calibration can select classes by marker text.
"""

from __future__ import annotations

import logging
from pathlib import Path

import mne
import numpy as np

from decoder.errors import DecoderInputError

logger = logging.getLogger(__name__)

#: Extensions handed to ``mne.io.read_raw``.
MNE_EXTENSIONS = (".fif", ".fif.gz", ".edf", ".bdf", ".gdf", ".vhdr", ".set")

#: Common amplifier rates; an estimated rate within 0.5 % snaps to one of these, because
#: CSV and XDF timestamps carry jitter (eeg-notebooks rounds them to the millisecond).
NOMINAL_RATES = (100.0, 128.0, 200.0, 250.0, 256.0, 500.0, 512.0, 1000.0, 1024.0, 2048.0)

#: XDF/LSL channel unit strings and their factor to volts.
_UNIT_TO_VOLTS = {
    "microvolts": 1e-6,
    "microvolt": 1e-6,
    "uv": 1e-6,
    "µv": 1e-6,
    "μv": 1e-6,
    "millivolts": 1e-3,
    "mv": 1e-3,
    "volts": 1.0,
    "volt": 1.0,
    "v": 1.0,
}

#: XDF channel type strings mapped to MNE channel types (anything else becomes ``misc``).
_XDF_TYPES = {
    "eeg": "eeg",
    "eog": "eog",
    "ecg": "ecg",
    "emg": "emg",
    "stim": "stim",
    "trigger": "stim",
    "misc": "misc",
    "aux": "misc",
}


def read_recording(path: str | Path, *, eeg_stream: str | None = None) -> mne.io.BaseRaw:
    """Read one recording into a preloaded ``Raw`` with markers as annotations.

    Parameters
    ----------
    path : str or Path
        An ``.xdf``, ``.csv`` (muselsl / eeg-notebooks), ``.fif``, ``.edf``, ``.bdf``,
        ``.gdf``, ``.vhdr`` or ``.set`` file.
    eeg_stream : str or None
        XDF only: name of the EEG stream when the file holds several.

    Returns
    -------
    raw : mne.io.BaseRaw
        Data in volts. Annotations carry the markers with their text as description.

    Raises
    ------
    DecoderInputError
        The file is missing, of an unknown kind, or unreadable as its kind.
    """
    path = Path(path)
    if not path.is_file():
        raise DecoderInputError(f"recording not found: {path}")
    name = path.name.lower()
    if name.endswith(".xdf") or name.endswith(".xdfz"):
        return _read_xdf(path, eeg_stream)
    if eeg_stream is not None:
        raise DecoderInputError(f"--eeg-stream only applies to XDF files, not {path.name}")
    if name.endswith(".csv"):
        return _read_muse_csv(path)
    if name.endswith(MNE_EXTENSIONS):
        return _read_mne(path)
    raise DecoderInputError(
        f"unknown recording type {path.name!r}: expected .xdf, .csv, .fif, .edf, .bdf, .gdf, "
        ".vhdr or .set"
    )


def _snap_rate(estimated: float) -> float:
    for rate in NOMINAL_RATES:
        if abs(estimated - rate) <= 0.005 * rate:
            return rate
    return round(estimated, 3)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


# --------------------------------------------------------------------------- CSV


def _read_muse_csv(path: Path) -> mne.io.RawArray:
    with path.open(encoding="utf-8", errors="replace") as f:
        header = f.readline().strip()
    columns = [c.strip() for c in header.split(",")]
    if columns[0].lower() != "timestamps":
        raise DecoderInputError(
            f"{path.name} is not a muselsl/eeg-notebooks CSV: the first column must be "
            f"'timestamps' (header starts {header[:60]!r})"
        )
    marker_cols = [i for i, c in enumerate(columns) if c.lower().startswith("marker")]
    if not marker_cols or len(columns) < 3:
        raise DecoderInputError(
            f"{path.name} has no 'Marker' column: expected timestamps, channels..., Marker"
        )
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise DecoderInputError(f"{path.name}: unreadable CSV row ({_first_line(exc)})") from exc
    if data.shape[1] != len(columns):
        raise DecoderInputError(
            f"{path.name}: rows have {data.shape[1]} values but the header names {len(columns)}"
        )
    if data.shape[0] < 2:
        raise DecoderInputError(f"{path.name} holds fewer than two samples")
    timestamps = data[:, 0]
    if not np.all(np.isfinite(data)):
        raise DecoderInputError(f"{path.name} contains empty or non-numeric values")
    span = timestamps[-1] - timestamps[0]
    if span <= 0 or np.any(np.diff(timestamps) < 0):
        raise DecoderInputError(f"{path.name}: timestamps are not increasing")
    sfreq = _snap_rate((len(timestamps) - 1) / span)

    chan_idx = [i for i in range(1, len(columns)) if i not in marker_cols]
    ch_names = [columns[i] for i in chan_idx]
    # The Muse "Right AUX" input is an auxiliary electrode socket, not scalp EEG.
    ch_types = ["misc" if "aux" in n.lower() else "eeg" for n in ch_names]
    info = mne.create_info(ch_names, sfreq, ch_types)
    raw = mne.io.RawArray(data[:, chan_idx].T * 1e-6, info, verbose=False)

    markers = np.zeros(len(timestamps))
    for i in marker_cols:
        markers = np.where(data[:, i] != 0, data[:, i], markers)
    idx = np.flatnonzero(markers)
    if idx.size:
        desc = [_marker_text(v) for v in markers[idx]]
        raw.set_annotations(mne.Annotations(idx / sfreq, np.zeros(idx.size), desc))
    if timestamps[0] > 1e9:  # Unix seconds (muselsl); older files use LSL local clock
        _set_meas_date(raw, timestamps[0])
    return raw


def _marker_text(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def _set_meas_date(raw: mne.io.BaseRaw, unix_time: float) -> None:
    from datetime import UTC, datetime

    # Annotations were set relative to the first sample; keep them there.
    annotations = raw.annotations.copy()
    raw.set_meas_date(datetime.fromtimestamp(unix_time, tz=UTC))
    raw.set_annotations(
        mne.Annotations(
            annotations.onset,
            annotations.duration,
            annotations.description,
            orig_time=raw.info["meas_date"],
        )
    )


# --------------------------------------------------------------------------- MNE formats


def _read_mne(path: Path) -> mne.io.BaseRaw:
    try:
        raw = mne.io.read_raw(path, preload=True, verbose="error")
    except Exception as exc:  # MNE raises many types for a bad file; the user needs one line
        raise DecoderInputError(f"cannot read {path.name}: {_first_line(exc)}") from exc
    if len(raw.annotations) == 0:
        stim = mne.pick_types(raw.info, meg=False, stim=True)
        if len(stim):
            # FIF and some EDF keep events on a trigger channel rather than as annotations.
            events = mne.find_events(raw, stim_channel=raw.ch_names[stim[0]], verbose="error")
            if len(events):
                onsets = (events[:, 0] - raw.first_samp) / raw.info["sfreq"]
                desc = [str(int(e)) for e in events[:, 2]]
                raw.set_annotations(
                    mne.Annotations(onsets, np.zeros(len(desc)), desc, orig_time=None)
                )
    return raw


# --------------------------------------------------------------------------- XDF


def _info_field(info: dict, key: str, default: str = "") -> str:
    value = info.get(key, [default])
    return str(value[0]) if isinstance(value, list) and value else str(value or default)


def _xdf_channels(stream: dict) -> list[dict]:
    desc = stream["info"].get("desc") or [None]
    desc = desc[0]
    if not desc:
        return []
    try:
        return list(desc["channels"][0]["channel"])
    except (KeyError, IndexError, TypeError):
        return []


def _is_marker_stream(stream: dict) -> bool:
    info = stream["info"]
    fmt = _info_field(info, "channel_format").lower()
    kind = _info_field(info, "type").lower()
    return fmt == "string" or "marker" in kind


def _read_xdf(path: Path, eeg_stream: str | None) -> mne.io.RawArray:
    import pyxdf

    if path.name.lower().endswith(".xdf"):
        with path.open("rb") as f:
            magic = f.read(4)
        # Checked here because pyxdf leaves the file open when it rejects one.
        if magic != b"XDF:":
            raise DecoderInputError(f"cannot read {path.name} as XDF: it lacks the XDF: header")
    try:
        streams, _header = pyxdf.load_xdf(
            str(path), synchronize_clocks=True, dejitter_timestamps=True
        )
    except Exception as exc:  # pyxdf raises many types for a corrupt file
        raise DecoderInputError(f"cannot read {path.name} as XDF: {_first_line(exc)}") from exc

    numeric = [
        s
        for s in streams
        if not _is_marker_stream(s) and float(_info_field(s["info"], "nominal_srate", "0")) > 0
    ]
    names = [_info_field(s["info"], "name") for s in numeric]
    if eeg_stream is not None:
        chosen = [s for s in numeric if _info_field(s["info"], "name") == eeg_stream]
        if not chosen:
            raise DecoderInputError(
                f"{path.name} has no regular-rate stream named {eeg_stream!r} "
                f"(streams: {', '.join(names) or 'none'})"
            )
    else:
        chosen = [s for s in numeric if _info_field(s["info"], "type").lower() == "eeg"]
        if len(chosen) > 1:
            raise DecoderInputError(
                f"{path.name} holds several EEG streams ({', '.join(names)}): "
                "pick one with --eeg-stream NAME"
            )
        if not chosen:
            raise DecoderInputError(
                f"{path.name} has no stream of type EEG (regular-rate streams: "
                f"{', '.join(names) or 'none'}): pick one with --eeg-stream NAME"
            )
    eeg = chosen[0]
    ts = np.asarray(eeg["time_stamps"], dtype=np.float64)
    series = np.asarray(eeg["time_series"], dtype=np.float64)
    stream_name = _info_field(eeg["info"], "name")
    if ts.size < 2:
        raise DecoderInputError(f"{path.name}: EEG stream {stream_name!r} holds no samples")
    sfreq = float(_info_field(eeg["info"], "nominal_srate"))
    n_ch = series.shape[1]

    ch_names, ch_types, scale = [], [], np.ones(n_ch)
    channels = _xdf_channels(eeg)
    for i in range(n_ch):
        ch = channels[i] if i < len(channels) else {}
        label = _info_field(ch, "label") if ch else ""
        ch_names.append(label or f"ch{i + 1}")
        ch_types.append(_XDF_TYPES.get(_info_field(ch, "type", "eeg").lower(), "misc"))
        # LSL EEG is microvolts by convention; a stated unit overrides that.
        unit = _info_field(ch, "unit", "microvolts").lower() if ch else "microvolts"
        scale[i] = _UNIT_TO_VOLTS.get(unit, 1e-6)
    if len(set(ch_names)) != len(ch_names):
        ch_names = [f"{n}-{i}" if ch_names.count(n) > 1 else n for i, n in enumerate(ch_names)]
    info = mne.create_info(ch_names, sfreq, ch_types)
    raw = mne.io.RawArray((series * scale).T, info, verbose=False)

    onsets, descs, dropped = [], [], 0
    sample_index = np.arange(ts.size, dtype=np.float64)
    for s in streams:
        if s is eeg or not _is_marker_stream(s) or len(s["time_stamps"]) == 0:
            continue
        mts = np.asarray(s["time_stamps"], dtype=np.float64)
        for t, value in zip(mts, s["time_series"], strict=True):
            if t < ts[0] or t > ts[-1]:
                dropped += 1
                continue
            # Map through the EEG timestamps, not t - t0, so a gap in the EEG stream does
            # not shift every later marker.
            onsets.append(np.interp(t, ts, sample_index) / sfreq)
            v = value[0] if len(value) else ""
            descs.append(v if isinstance(v, str) else _marker_text(float(v)))
    if dropped:
        logger.warning("%s: %d markers outside the EEG stream were dropped", path.name, dropped)
    if onsets:
        order = np.argsort(onsets, kind="stable")
        raw.set_annotations(
            mne.Annotations(
                np.asarray(onsets)[order],
                np.zeros(len(onsets)),
                [descs[i] for i in order],
            )
        )
    return raw
