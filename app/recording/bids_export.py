"""Export a finished session recording to BIDS (EEG-BIDS) with mne-bids.

The XDF (or any file :func:`decoder.readers.read_recording` reads) becomes an EDF file in a
BIDS tree, with channels in ``*_channels.tsv`` and the sidecar JSON mne-bids writes. EDF
because its writer (edfio) is installed; BrainVision would need pybv.

``*_events.tsv`` holds one row per marker with a normalised ``trial_type``: ``move`` (every
agent move; its id in ``move_id`` and the decoder's P(error) in ``p_error`` when the file holds
the ``ErrP`` stream), ``error`` / ``correct`` (ground truth or scripted labels, with the
``move_id`` of the move they label), ``placement``, ``pause`` / ``resume``, agent events
(``iteration``, ``status``, ...) and ``other``; the marker's text stays in ``marker``.

The measurement date is the XDF header's ``datetime``. EDF stores whole 1-s data records:
the tail that does not fill one is dropped and said so (never padded). The tree is written
into a temporary folder beside the dataset and moved into place only when complete.
"""

from __future__ import annotations

import json
import logging
import math
import re
import shutil
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from app.errors import UserError
from app.streams.markers import parse_move

logger = logging.getLogger(__name__)

_LABEL = re.compile(r"^[A-Za-z0-9]+$")

#: Label markers and the trial type they become.
_LABELS = {
    "error": "error",
    "correct": "correct",
    "scripted-error": "error",
    "scripted-correct": "correct",
}

#: Codes of the normalised trial types in the events array (BIDS needs a ``value``).
TRIAL_TYPES = {
    "move": 1,
    "error": 2,
    "correct": 3,
    "placement": 4,
    "pause": 5,
    "resume": 6,
    "iteration": 7,
    "status": 8,
    "other": 9,
}

_COLUMNS = {
    "move_id": "Id of the agent move (the marker of a move, or the move a label belongs to).",
    "p_error": "Decoded P(error) of the move, from the session's ErrP stream (n/a: none).",
    "marker": "The marker text as recorded.",
}


#: Highest mains frequency accepted (50 or 60 Hz in practice; 400 Hz on aircraft power).
MAX_LINE_FREQ = 400.0


def normalise_marker(text: str) -> tuple[str, int | None]:
    """``(trial_type, move_id)`` of one marker text."""
    move = parse_move(text)
    if move is not None:
        return "move", move.move_id
    label = _LABELS.get(text.strip().lower())
    if label is not None:
        return label, None
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):  # junk, or nested deeper than the parser goes
        return "other", None
    if isinstance(doc, dict):
        if "placement" in doc:
            return "placement", None
        kind = str(doc.get("event", ""))
        if kind in ("pause", "resume", "iteration", "status"):
            return kind, None
        if kind:
            return "status" if kind in ("stop", "decoder-start") else "other", None
    return "other", None


def xdf_datetime(path: Path) -> datetime | None:
    """The ``<datetime>`` of an XDF file's header chunk (``None`` when absent)."""
    with path.open("rb") as f:
        if f.read(4) != b"XDF:":
            return None
        nbytes = int.from_bytes(f.read(1), "little")
        length = int.from_bytes(f.read(nbytes), "little")
        chunk = f.read(min(length, 1 << 16))
    if chunk[:2] != b"\x01\x00":  # FileHeader tag
        return None
    found = re.search(rb"<datetime>([^<]+)</datetime>", chunk)
    if not found:
        return None
    try:
        return datetime.strptime(found.group(1).decode().strip(), "%Y-%m-%dT%H:%M:%S%z")
    except ValueError:
        return None


def xdf_p_errors(path: Path) -> dict[int, float]:
    """``move_id -> P(error)`` from the file's ``ErrP`` stream(s) (empty when none)."""
    import pyxdf

    from app.streams.markers import ERRP_TYPE, read_errp_samples
    from decoder.session_streams import own_streams

    try:
        streams, header = pyxdf.load_xdf(str(path), select_streams=[{"type": ERRP_TYPE}])
    except Exception:  # no ErrP stream: pyxdf raises rather than returning nothing
        return {}
    out: dict[int, float] = {}
    for s in own_streams(streams, header):  # a session file: its own ErrP stream only
        try:
            found = read_errp_samples(s["time_series"], s["info"]["name"][0])
        except ValueError as exc:
            raise UserError(f"{path.name}: {exc}") from None
        out.update({k: math.nan if p is None else p for k, p in found.items()})
    return out


def _events(raw, p_errors: dict[int, float]) -> tuple[list[str], list[dict[str, object]]]:
    """Normalised trial type and extra columns per annotation (in onset order)."""
    ann = raw.annotations
    order = np.argsort(np.asarray(ann.onset), kind="stable")
    onsets = np.asarray(ann.onset)[order]
    texts = [str(ann.description[i]) for i in order]
    kinds = [normalise_marker(t) for t in texts]
    move_times = np.array([o for o, (k, _) in zip(onsets, kinds, strict=True) if k == "move"])
    move_ids = [i for k, i in kinds if k == "move"]
    types, rows = [], []
    for onset, (kind, move_id), text in zip(onsets, kinds, texts, strict=True):
        if kind in ("error", "correct") and move_times.size:
            # A label is stamped with its move's marker time.
            j = int(np.argmin(np.abs(move_times - onset)))
            if abs(move_times[j] - onset) < 0.05:
                move_id = move_ids[j]
        p = p_errors.get(move_id) if kind == "move" and move_id is not None else None
        types.append(kind)
        rows.append(
            {
                "move_id": "n/a" if move_id is None else str(int(move_id)),
                "p_error": "n/a" if p is None or not np.isfinite(p) else f"{p:.6f}",
                "marker": text.replace("\t", " ").replace("\n", " "),
            }
        )
    return types, rows


def _add_columns(events_tsv: Path, types: list[str], rows: list[dict[str, object]]) -> None:
    """Append ``move_id``, ``p_error`` and ``marker`` to mne-bids' events.tsv (and its JSON)."""
    import csv

    with events_tsv.open(newline="", encoding="utf-8") as f:
        table = list(csv.DictReader(f, delimiter="\t"))
    if [r["trial_type"] for r in table] != types:
        raise UserError(
            f"mne-bids wrote {len(table)} events for {len(types)} markers: cannot add the "
            "move columns (report this with the recording)"
        )
    fields = [*table[0].keys(), *_COLUMNS] if table else ["onset", "duration", *_COLUMNS]
    with events_tsv.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=fields, delimiter="\t", lineterminator="\n")
        w.writeheader()
        for r, extra in zip(table, rows, strict=True):
            w.writerow({**r, **extra})
    sidecar = events_tsv.with_suffix(".json")
    doc = json.loads(sidecar.read_text(encoding="utf-8")) if sidecar.exists() else {}
    for name, text in _COLUMNS.items():
        doc[name] = {"Description": text}
    doc.setdefault("trial_type", {})["Levels"] = {
        "move": "an agent move shown to the participant (its marker)",
        "error": "label: the move was an error (ground truth or scripted)",
        "correct": "label: the move was correct (ground truth or scripted)",
        "placement": "the agent was placed on a cell (a rollout start), not moved; never decoded",
        "pause": "the operator paused the session (a break)",
        "resume": "the session resumed after a break",
        "iteration": "an IRL iteration ended",
        "status": "a session status change",
        "other": "any other marker (its text in 'marker')",
    }
    sidecar.write_text(json.dumps(doc, indent=2), encoding="utf-8")


def _whole_records(raw) -> float:
    """Crop to whole 1-s EDF records; return the seconds dropped."""
    sfreq = raw.info["sfreq"]
    n = raw.n_times
    keep = int(n // sfreq * sfreq) if float(sfreq).is_integer() else n
    if keep in (0, n):
        return 0.0
    dropped = (n - keep) / sfreq
    raw.crop(tmax=(keep - 1) / sfreq)
    return dropped


def export_bids(
    recording: str | Path,
    bids_root: str | Path,
    subject: str,
    *,
    session: str | None = None,
    task: str = "errp",
    run: int | None = None,
    eeg_stream: str | None = None,
    line_freq: float = 50.0,
    overwrite: bool = False,
    dataset_name: str = "",
    authors: tuple[str, ...] = (),
    allow_truncated: bool = False,
):
    """Write one recording into a BIDS dataset.

    Parameters
    ----------
    recording : str or Path
        Session file (``.xdf`` from a session or ``errp-irl record``, or FIF/EDF/... ).
    bids_root : str or Path
        Root folder of the BIDS dataset (created if needed).
    subject, session, task : str
        BIDS entities (letters and digits only).
    run : int | None
        BIDS run number.
    eeg_stream : str | None
        XDF only: which EEG stream when there are several.
    line_freq : float
        Mains frequency written to the sidecar (BIDS requires it).
    overwrite : bool
        Replace files of the same entities.
    allow_truncated : bool
        Export what is readable of a truncated or damaged XDF (else refused).
    dataset_name, authors : str, tuple of str
        ``dataset_description.json`` (from the config's ``[bids]`` section).

    Returns
    -------
    bids_path : mne_bids.BIDSPath
        Path of the written EEG file (in ``bids_root``).
    """
    if not 0 < line_freq <= MAX_LINE_FREQ:
        raise UserError(
            f"--line-freq {line_freq:g} is not a mains frequency: give 50 or 60 (Hz, > 0 and at "
            f"most {MAX_LINE_FREQ:g})"
        )
    if run is not None and run < 1:
        raise UserError(f"--run {run} must be a positive run number (1, 2, ...)")
    for key, value in (("subject", subject), ("session", session), ("task", task)):
        if value is not None and not _LABEL.match(value):
            raise UserError(f"BIDS {key} {value!r} may only hold letters and digits")
    # MNE and MNE-BIDS load only once the arguments passed (a bad one is refused at once).
    import mne
    from mne_bids import BIDSPath, make_dataset_description, write_raw_bids

    from decoder.errors import DecoderInputError
    from decoder.readers import read_recording

    recording = Path(recording)
    try:
        raw = read_recording(recording, eeg_stream=eeg_stream, allow_truncated=allow_truncated)
    except DecoderInputError as exc:
        raise UserError(str(exc)) from None
    raw.info["line_freq"] = line_freq
    is_xdf = recording.suffix.lower() == ".xdf"
    if is_xdf:
        when = xdf_datetime(recording)
        if when is not None:
            # the header holds local time with its offset; MNE takes UTC only
            raw.set_meas_date(when.astimezone(UTC))
    n_markers = len(raw.annotations)
    dropped = _whole_records(raw)
    if dropped:
        cut = n_markers - len(raw.annotations)  # cropping takes their markers too
        logger.warning(
            "EDF stores whole 1-s records: the last %.3f s of EEG%s are not in the export",
            dropped,
            f" and the {cut} marker{'s' if cut != 1 else ''} in it" if cut else "",
        )
    types, rows = _events(raw, xdf_p_errors(recording) if is_xdf else {})
    onsets = np.sort(np.asarray(raw.annotations.onset))
    raw.set_annotations(
        mne.Annotations(onsets, np.zeros(len(types)), types, orig_time=raw.annotations.orig_time)
    )

    root = Path(bids_root)
    entities = dict(subject=subject, session=session, task=task, run=run, datatype="eeg")
    final = BIDSPath(**entities, root=root)
    if final.fpath.exists() and not overwrite:
        raise UserError(f"{final.basename} already exists in {root}: pass --overwrite")
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}-", dir=root.parent))
    try:
        _seed_staging(root, staging, final)
        staged = BIDSPath(**entities, root=staging)
        try:
            write_raw_bids(
                raw,
                staged,
                event_id={k: TRIAL_TYPES[k] for k in sorted(set(types))} or None,
                format="EDF",
                allow_preload=True,
                overwrite=True,
                verbose="error",
            )
        except (ValueError, RuntimeError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise UserError(f"cannot export {recording.name} to BIDS: {first}") from None
        except OSError as exc:
            # numpy's tofile says only "N requested and M written" when the disk fills up
            detail = exc.strerror or str(exc)
            raise UserError(
                f"writing the BIDS files of {recording.name} failed ({detail}): the disk is full "
                f"or a file-size limit was reached; free some disk space and export again "
                f"({root} is unchanged)"
            ) from None
        if types:
            tsv = staged.copy().update(suffix="events", extension=".tsv")
            _add_columns(tsv.fpath, types, rows)
        if dataset_name or authors:
            make_dataset_description(
                path=staging,
                name=dataset_name or "errp-irl sessions",
                authors=list(authors) or None,
                overwrite=True,
                verbose="error",
            )
        _move_into(staging, root)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final


def _seed_staging(root: Path, staging: Path, final) -> None:
    """Copy what mne-bids updates in place (top-level files, the scans file) into staging."""
    if not root.is_dir():
        return
    for item in root.iterdir():
        if item.is_file():
            shutil.copy2(item, staging / item.name)
    scans = (
        list(final.fpath.parent.parent.glob("*_scans.tsv")) if final.fpath.parent.exists() else []
    )
    for file in scans:
        target = staging / file.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(file, target)


def _move_into(staging: Path, root: Path) -> None:
    """Move every file of the finished staging tree into ``root`` (replacing older ones)."""
    for file in sorted(p for p in staging.rglob("*") if p.is_file()):
        target = root / file.relative_to(staging)
        target.parent.mkdir(parents=True, exist_ok=True)
        file.replace(target)
