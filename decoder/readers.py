"""Read recordings into MNE ``Raw`` objects with their markers as annotations.

Supported: XDF (LabRecorder, via pyxdf), FIF, EDF/BDF/GDF, BrainVision, EEGLAB (via
``mne.io.read_raw``) and the muselsl / eeg-notebooks CSV
(``timestamps, TP9, AF7, AF8, TP10, Right AUX, Marker``), and epochs: MNE ``-epo.fif`` and
epoched EEGLAB ``.set``. Every reader returns a preloaded ``Raw`` in volts whose annotations
hold the markers; descriptions are the marker strings (numbers become ``"1"``, ``"2"``...),
so calibration can select classes by marker text.

Epochs become a continuous ``Raw`` (:func:`epochs_to_raw`): the epochs back to back, each
marked at its time zero with its event name, a ``BAD_gap`` where one epoch ends and the next
begins (no window may span two epochs), and the first epochs played backwards in front as
the causal filter's warm-up. :func:`epochs_span` gives the span of each epoch, so that an
epoch window outside it is refused with the flag to change.
"""

from __future__ import annotations

import logging
from pathlib import Path

import mne
import numpy as np

from decoder.channels import infer_types
from decoder.errors import DecoderInputError
from decoder.session_streams import own_streams
from decoder.units import scale_to_uv

logger = logging.getLogger(__name__)

#: Extensions handed to ``mne.io.read_raw``.
MNE_EXTENSIONS = (".fif", ".fif.gz", ".edf", ".bdf", ".gdf", ".vhdr", ".set")

#: Common amplifier rates; an estimated rate within 0.5 % snaps to one of these, because
#: CSV and XDF timestamps carry jitter (eeg-notebooks rounds them to the millisecond).
NOMINAL_RATES = (100.0, 128.0, 200.0, 250.0, 256.0, 500.0, 512.0, 1000.0, 1024.0, 2048.0)

#: Annotation description of a timestamp gap (the first sample after it): an epoch whose
#: window spans one is rejected as ``gap``, as the online decoder rejects it.
GAP_ANNOTATION = "BAD_gap"

#: A step between timestamps above this many sample periods is a gap (as online).
GAP_FACTOR = 2.5

#: Suffixes of MNE epochs files.
EPOCHS_SUFFIXES = ("-epo.fif", "_epo.fif", "-epo.fif.gz", "_epo.fif.gz")

#: Seconds of epochs, played backwards, put before the first epoch of an epochs file: the
#: causal filter's warm-up (decoder.preprocessing.warmup_seconds) falls on them.
EPOCHS_LEAD_SECONDS = 10.0

#: Start of ``info["description"]`` of a ``Raw`` made from epochs; the span follows.
EPOCHS_TAG = "errp-irl epochs"


def read_recording(
    path: str | Path,
    *,
    eeg_stream: str | None = None,
    marker_stream: str | None = None,
    allow_truncated: bool = False,
) -> mne.io.BaseRaw:
    """Read one recording into a preloaded ``Raw`` with markers as annotations.

    Parameters
    ----------
    path : str or Path
        An ``.xdf``, ``.csv`` (muselsl / eeg-notebooks), ``.fif``, ``.edf``, ``.bdf``,
        ``.gdf``, ``.vhdr`` or ``.set`` file; epochs (``-epo.fif``, epoched ``.set``) too.
    eeg_stream : str or None
        XDF only: name of the EEG stream when the file holds several.
    marker_stream : str or None
        XDF only: name of the marker stream. By default the streams of LSL type ``Markers``
        (any case), or every string stream when there is none of that type.
    allow_truncated : bool
        XDF only: read what a truncated file holds (with a warning) instead of refusing it.

    Returns
    -------
    raw : mne.io.BaseRaw
        Data in volts (whatever unit the file states). Channel types from the file and the
        channel names (:func:`decoder.channels.infer_types`). Annotations carry the markers
        with their text as description, and ``BAD_gap`` at the first sample after each
        timestamp gap (XDF). Non-finite samples are kept as they are; the chain marks them.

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
        return _read_xdf(path, eeg_stream, marker_stream, allow_truncated)
    if eeg_stream is not None or marker_stream is not None:
        raise DecoderInputError(
            f"--eeg-stream and --marker-stream only apply to XDF files, not {path.name}"
        )
    if name.endswith(".csv"):
        return _read_muse_csv(path)
    if name.endswith(EPOCHS_SUFFIXES):
        return _read_epochs(path)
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
    if not np.all(np.isfinite(timestamps)):
        raise DecoderInputError(f"{path.name} has empty or non-numeric timestamps")
    span = timestamps[-1] - timestamps[0]
    if span <= 0 or np.any(np.diff(timestamps) < 0):
        raise DecoderInputError(f"{path.name}: timestamps are not increasing")
    sfreq = _snap_rate((len(timestamps) - 1) / span)

    chan_idx = [i for i in range(1, len(columns)) if i not in marker_cols]
    ch_names = [columns[i] for i in chan_idx]
    # The Muse "Right AUX" input is an auxiliary electrode socket, not scalp EEG: the name
    # rules type it misc.
    ch_types = infer_types(ch_names, [None] * len(ch_names))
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


def _read_epochs(path: Path) -> mne.io.BaseRaw:
    try:
        if path.name.lower().endswith(".set"):
            epochs = mne.read_epochs_eeglab(path, verbose="error")
        else:
            epochs = mne.read_epochs(path, preload=True, verbose="error")
    except Exception as exc:  # MNE raises many types for a bad file; the user needs one line
        raise DecoderInputError(f"cannot read {path.name}: {_first_line(exc)}") from exc
    if path.name.lower().endswith(".set"):
        names = _eeglab_time_locking_events(path)
        if names is not None and len(names) == len(epochs):
            # MNE names an epoch holding several events by all of them ("correct/error");
            # the marker is the one at the epoch's time zero.
            ids = {n: i + 1 for i, n in enumerate(dict.fromkeys(names))}
            epochs.events[:, 2] = [ids[n] for n in names]
            epochs.event_id = ids
    return epochs_to_raw(epochs, path.name)


def _eeglab_time_locking_events(path: Path) -> list[str] | None:
    """Per epoch of an epoched EEGLAB file, the type of its event at latency 0 (or ``None``).

    ``None`` when the file cannot be read this way (MATLAB v7.3 files need HDF5) or an epoch
    lacks the fields; MNE's names are kept then.
    """
    from scipy.io import loadmat

    try:
        mat = loadmat(path, squeeze_me=True, struct_as_record=False)
        epochs = mat["epoch"] if "epoch" in mat else mat["EEG"].epoch
        out = []
        for ep in np.atleast_1d(epochs):
            types = np.atleast_1d(ep.eventtype)
            lat = np.atleast_1d(ep.eventlatency).astype(float)
            out.append(str(types[int(np.argmin(np.abs(lat)))]))
        return out
    except Exception:  # any layout we do not know: MNE's own names stand
        return None


def _looks_epoched(exc: BaseException) -> bool:
    """MNE's raw readers refusing a file because it holds epochs."""
    text = str(exc).lower()
    return "no raw data" in text or "read_epochs" in text or "number of trials" in text


def epochs_to_raw(epochs: mne.BaseEpochs, name: str = "epochs") -> mne.io.RawArray:
    """Epochs as one continuous ``Raw`` the causal chain can run through.

    Parameters
    ----------
    epochs : mne.Epochs
        Any epochs; their event names become the marker texts.
    name : str
        For messages.

    Returns
    -------
    raw : mne.io.RawArray
        The epochs back to back after :data:`EPOCHS_LEAD_SECONDS` of the first epochs in
        reverse order (no markers there); an annotation with the event name at each epoch's
        time zero, ``BAD_gap`` at each epoch's first sample; ``info["description"]`` records
        the span (:func:`epochs_span`).

    Raises
    ------
    DecoderInputError
        No epochs, or epochs whose time zero lies outside them.
    """
    data = epochs.get_data(copy=True)
    if len(data) == 0:
        raise DecoderInputError(f"{name} holds no epochs")
    sfreq = float(epochs.info["sfreq"])
    times = epochs.times
    zero = int(np.argmin(np.abs(times)))
    if abs(times[zero]) > 0.5 / sfreq:
        raise DecoderInputError(
            f"{name}: the epochs ({times[0]:g} to {times[-1]:g} s) do not contain their event "
            "(time 0): cannot place the markers"
        )
    n_t = data.shape[2]
    lead_epochs = min(len(data), int(np.ceil(EPOCHS_LEAD_SECONDS * sfreq / n_t)))
    lead = data[:lead_epochs][::-1, :, ::-1]  # played backwards: continuous with epoch 0
    reps = int(np.ceil(EPOCHS_LEAD_SECONDS * sfreq / (lead_epochs * n_t)))
    lead = np.concatenate([lead] * reps)
    names = {code: label for label, code in epochs.event_id.items()}
    first = len(lead) * n_t
    starts = first + n_t * np.arange(len(data))
    onsets = (starts + zero) / sfreq
    desc = [names.get(int(code), str(int(code))) for code in epochs.events[:, 2]]
    gap_onsets = starts[1:] / sfreq
    info = epochs.info.copy()
    with info._unlock():
        info["description"] = f"{EPOCHS_TAG} {float(times[0])!r} {float(times[-1])!r}"
    continuous = np.concatenate([*lead, *data], axis=1)
    raw = mne.io.RawArray(continuous, info, verbose="error")
    ann = mne.Annotations(
        np.concatenate([onsets, gap_onsets]),
        np.zeros(len(onsets) + len(gap_onsets)),
        desc + ["BAD_gap"] * len(gap_onsets),
        orig_time=None,
    )
    raw.set_annotations(ann)
    stated = raw.get_channel_types()
    types = infer_types(raw.ch_names, stated)
    changed = {n: t for n, t, s in zip(raw.ch_names, types, stated, strict=True) if t != s}
    if changed:
        raw.set_channel_types(changed, on_unit_change="ignore", verbose="error")
    return raw


def epochs_span(raw: mne.io.BaseRaw) -> tuple[float, float] | None:
    """``(first, last)`` sample time of each epoch of a ``Raw`` made by :func:`epochs_to_raw`.

    ``None`` for a continuous recording.
    """
    text = raw.info.get("description") or ""
    if not text.startswith(EPOCHS_TAG):
        return None
    parts = text[len(EPOCHS_TAG) :].split()
    return float(parts[0]), float(parts[1])


def check_window(raws, names, tmin: float, tmax: float) -> None:
    """Refuse an epoch window that runs outside the span of epochs read from an epochs file.

    Raises
    ------
    DecoderInputError
        Naming the recording, both spans and the flag to change (``--tmin``/``--tmax``).
    """
    for raw, name in zip(raws, names, strict=True):
        span = epochs_span(raw)
        if span is None:
            continue
        half = 0.5 / raw.info["sfreq"]
        last = span[1] + 1.0 / raw.info["sfreq"]  # the window [tmin, tmax) ends after a sample
        problems = []
        if tmin < span[0] - half:
            problems.append(f"--tmin {np.ceil(span[0] * 100) / 100:g}")
        if tmax > last + half:
            problems.append(f"--tmax {np.floor(span[1] * 100) / 100:g}")
        if problems:
            raise DecoderInputError(
                f"{name}: the epoch window {tmin:g} to {tmax:g} s runs past the epochs in the "
                f"file ({span[0]:.3f} to {span[1]:.3f} s): pass {' and '.join(problems)}"
            )


def _read_mne(path: Path) -> mne.io.BaseRaw:
    try:
        raw = mne.io.read_raw(path, preload=True, verbose="error")
    except Exception as exc:  # MNE raises many types for a bad file; the user needs one line
        if _looks_epoched(exc):
            return _read_epochs(path)
        raise DecoderInputError(f"cannot read {path.name}: {_first_line(exc)}") from exc
    # EDF/BDF/GDF without type information bring EOG, ECG, trigger channels in as EEG.
    stated = raw.get_channel_types()
    types = infer_types(raw.ch_names, stated)
    changed = {n: t for n, t, s in zip(raw.ch_names, types, stated, strict=True) if t != s}
    if changed:
        raw.set_channel_types(changed, on_unit_change="ignore", verbose="error")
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


class _LogCollector(logging.Handler):
    """Keeps pyxdf's log records instead of printing them (its tracebacks are not for users)."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def _load_xdf_quietly(path: Path) -> tuple[list, list[logging.LogRecord]]:
    import pyxdf

    pyxdf_logger = logging.getLogger("pyxdf")
    collector = _LogCollector()
    old_propagate, old_level = pyxdf_logger.propagate, pyxdf_logger.level
    pyxdf_logger.addHandler(collector)
    pyxdf_logger.propagate = False
    pyxdf_logger.setLevel(logging.DEBUG)
    try:
        # Dejittering fits a line per segment; segments break wherever a step exceeds
        # GAP_FACTOR sample periods, the online decoder's gap rule, so a gap survives
        # dejittering (by default pyxdf breaks only above 1 s or 500 samples and smooths
        # shorter gaps away).
        streams, header = pyxdf.load_xdf(
            str(path),
            synchronize_clocks=True,
            dejitter_timestamps=True,
            jitter_break_threshold_seconds=0.0,
            jitter_break_threshold_samples=GAP_FACTOR,
        )
        streams = own_streams(streams, header)  # a session file: its own streams only
    except Exception as exc:  # pyxdf raises many types for a corrupt file
        raise DecoderInputError(f"cannot read {path.name} as XDF: {_first_line(exc)}") from exc
    finally:
        pyxdf_logger.removeHandler(collector)
        pyxdf_logger.propagate, pyxdf_logger.level = old_propagate, old_level
    return streams, collector.records


def _marker_streams(streams: list, eeg: dict, path: Path, marker_stream: str | None) -> list:
    candidates = [
        s for s in streams if s is not eeg and _is_marker_stream(s) and len(s["time_stamps"])
    ]
    if marker_stream is not None:
        chosen = [s for s in candidates if _info_field(s["info"], "name") == marker_stream]
        if not chosen:
            names = [_info_field(s["info"], "name") for s in candidates]
            raise DecoderInputError(
                f"{path.name} has no marker stream named {marker_stream!r} (marker streams "
                f"with samples: {', '.join(names) or 'none'})"
            )
        return chosen
    # Streams typed Markers are the experiment's events; other string streams (a device's
    # ping echoes, a response log) are only used when no stream says it holds markers.
    typed = [s for s in candidates if _info_field(s["info"], "type").lower() == "markers"]
    return typed or candidates


#: Deviation of the timestamps' rate from the declared one that is said (a warning) and that
#: refuses the file: the live session's rule (app.streams.rate), so a block the session
#: would refuse live is not calibrated on offline either.
RATE_WARN_SHARE, RATE_REFUSE_SHARE = 0.02, 0.10
#: Seconds the EEG timestamps may step back before the reader calls it a clock reset (less
#: is the jitter of chunked delivery where two dejittered segments meet).
BACKWARD_JUMP = 1.0


def _check_time_base(name: str, stream: str, ts: np.ndarray, sfreq: float) -> None:
    """Refuse EEG timestamps that jump back or run at another rate than the declared one.

    A backward jump (a clock reset) would place every later marker on the wrong samples; a
    stream declaring 512 Hz stamped at 256 Hz would be filtered and epoched on the wrong
    time base. The rate is taken from the median step (robust to gaps).
    """
    steps = np.diff(ts)
    back = np.flatnonzero(steps < -BACKWARD_JUMP)
    if back.size:
        k = int(back[0])
        raise DecoderInputError(
            f"{name}: the timestamps of {stream!r} jump back by {-steps[k]:.3g} s at sample "
            f"{k + 1} (a clock reset?): markers after it cannot be placed; cut the recording "
            "there or record again"
        )
    positive = steps[steps > 0]
    if not positive.size:
        return
    stamped = 1.0 / float(np.median(positive))
    off = abs(stamped - sfreq) / sfreq
    what = f"{name}: {stream!r} declares {sfreq:g} Hz but its timestamps run at {stamped:.1f} Hz"
    if off > RATE_REFUSE_SHARE:
        raise DecoderInputError(
            f"{what} ({100 * off:.0f} % off): its time base is wrong; fix the amplifier's rate "
            "setting and record again"
        )
    if off > RATE_WARN_SHARE:
        logger.warning("%s (%.1f %% off): epochs may be misplaced", what, 100 * off)


#: Seconds beyond either end of the EEG within which a marker is expected to fall (a
#: session's opening and closing events, a label stamped at the end of its move's window).
EDGE_SECONDS = 1.0


def _say_outside(name: str, outside: list[float]) -> None:
    """Say how many markers fell outside the EEG, and how far: a handful at the very ends
    (a session's closing events) is information, others a warning (they name moves whose
    EEG is not in the file)."""
    far = max(outside)
    n = len(outside)
    what = (
        f"{name}: {n} marker{'s' if n != 1 else ''} outside the EEG stream "
        f"({'up to ' if n > 1 else ''}{far:.2f} s beyond its ends) "
        f"{'were' if n != 1 else 'was'} left out"
    )
    if far <= EDGE_SECONDS:
        logger.info("%s: the recording's edges", what)
    else:
        logger.warning("%s: their EEG is not in the file", what)


def _read_xdf(
    path: Path, eeg_stream: str | None, marker_stream: str | None, allow_truncated: bool
) -> mne.io.RawArray:
    if path.name.lower().endswith(".xdf"):
        with path.open("rb") as f:
            magic = f.read(4)
        # Checked here because pyxdf leaves the file open when it rejects one.
        if magic != b"XDF:":
            raise DecoderInputError(f"cannot read {path.name} as XDF: it lacks the XDF: header")
    streams, records = _load_xdf_quietly(path)
    damaged = [r for r in records if r.levelno >= logging.ERROR]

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
        # LSL types are not case-normalised: MNE-LSL's player announces "eeg".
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
    if series.ndim != 2 or series.shape[1] == 0:
        raise DecoderInputError(f"{path.name}: EEG stream {stream_name!r} has no channels")
    if ts.size < 2:
        raise DecoderInputError(f"{path.name}: EEG stream {stream_name!r} holds no samples")
    if damaged:
        first = damaged[0].getMessage().strip().splitlines()[0]
        what = (
            f"{path.name} is truncated or damaged ({first}); {ts.size} samples "
            f"({ts[-1] - ts[0]:.1f} s) of {stream_name!r} were readable"
        )
        if not allow_truncated:
            raise DecoderInputError(f"{what}: pass --allow-truncated to use them")
        logger.warning("%s; using them (--allow-truncated)", what)
    sfreq = float(_info_field(eeg["info"], "nominal_srate"))
    _check_time_base(path.name, stream_name, ts, sfreq)
    n_ch = series.shape[1]

    ch_names, stated, units = [], [], []
    channels = _xdf_channels(eeg)
    for i in range(n_ch):
        ch = channels[i] if i < len(channels) else {}
        label = _info_field(ch, "label") if ch else ""
        ch_names.append(label or f"ch{i + 1}")
        stated.append(_info_field(ch, "type") if ch else "")
        units.append(_info_field(ch, "unit") if ch else "")
    # A stream without per-channel types states one for all of them (its LSL type).
    stream_type = _info_field(eeg["info"], "type")
    stated = [t or stream_type for t in stated]
    ch_types = infer_types(ch_names, stated)
    # Units apply to voltage channels; a trigger or counter channel keeps its numbers.
    scale = np.array(
        [
            scale_to_uv(u) * 1e-6 if t in ("eeg", "eog", "ecg", "emg") else 1.0
            for u, t in zip(units, ch_types, strict=True)
        ]
    )
    if len(set(ch_names)) != len(ch_names):
        ch_names = [f"{n}-{i}" if ch_names.count(n) > 1 else n for i, n in enumerate(ch_names)]
    info = mne.create_info(ch_names, sfreq, ch_types)
    with np.errstate(over="ignore", invalid="ignore"):
        raw = mne.io.RawArray((series * scale).T, info, verbose=False)

    onsets, descs, outside = [], [], []
    sample_index = np.arange(ts.size, dtype=np.float64)
    for s in _marker_streams(streams, eeg, path, marker_stream):
        mts = np.asarray(s["time_stamps"], dtype=np.float64)
        for t, value in zip(mts, s["time_series"], strict=True):
            if t < ts[0] or t > ts[-1]:
                outside.append(ts[0] - t if t < ts[0] else t - ts[-1])
                continue
            # Map through the EEG timestamps, not t - t0, so a gap in the EEG stream does
            # not shift every later marker.
            onsets.append(np.interp(t, ts, sample_index) / sfreq)
            v = value[0] if len(value) else ""
            descs.append(v if isinstance(v, str) else _marker_text(float(v)))
    if outside:
        _say_outside(path.name, outside)
    gaps = np.flatnonzero(np.diff(ts) > GAP_FACTOR / sfreq) + 1
    onsets += list(gaps / sfreq)
    descs += [GAP_ANNOTATION] * gaps.size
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
