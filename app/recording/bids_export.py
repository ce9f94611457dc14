"""Export a finished session recording to BIDS (EEG-BIDS) with mne-bids.

The XDF (or any file :func:`decoder.readers.read_recording` reads) becomes an EDF file in a
BIDS tree, with its markers in ``*_events.tsv``, channels in ``*_channels.tsv`` and the
sidecar JSON mne-bids writes. EDF because its writer (edfio) is installed; BrainVision
would need pybv.
"""

from __future__ import annotations

import re
from pathlib import Path

from app.errors import UserError

_LABEL = re.compile(r"^[A-Za-z0-9]+$")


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
):
    """Write one recording into a BIDS dataset.

    Parameters
    ----------
    recording : str or Path
        Session file (``.xdf`` from ``errp-irl record``, or FIF/EDF/... ).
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

    Returns
    -------
    bids_path : mne_bids.BIDSPath
        Path of the written EEG file.
    """
    from mne_bids import BIDSPath, write_raw_bids

    from decoder.errors import DecoderInputError
    from decoder.readers import read_recording

    for key, value in (("subject", subject), ("session", session), ("task", task)):
        if value is not None and not _LABEL.match(value):
            raise UserError(f"BIDS {key} {value!r} may only hold letters and digits")
    try:
        raw = read_recording(recording, eeg_stream=eeg_stream)
    except DecoderInputError as exc:
        raise UserError(str(exc)) from None
    raw.info["line_freq"] = line_freq
    bids_path = BIDSPath(
        subject=subject, session=session, task=task, run=run, root=Path(bids_root), datatype="eeg"
    )
    try:
        write_raw_bids(
            raw,
            bids_path,
            format="EDF",
            allow_preload=True,
            overwrite=overwrite,
            verbose="error",
        )
    except FileExistsError:
        raise UserError(
            f"{bids_path.basename} already exists in {bids_root}: pass --overwrite"
        ) from None
    except (ValueError, RuntimeError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise UserError(f"cannot export {Path(recording).name} to BIDS: {first}") from None
    return bids_path
