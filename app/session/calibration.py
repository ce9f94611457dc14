"""Calibrating a decoder on a session's calibration block (the demo, ``session --calibrate``,
the simulated closed loop)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.config import DecoderConfig
from app.errors import UserError
from app.streams.markers import CORRECT_LABEL, ERROR_LABEL


def calibrate_block(
    result: Any,
    eeg_stream: str,
    out: Path,
    *,
    labels: str = "truth",
    settings: DecoderConfig | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Calibrate a decoder on a block: ``out/model.skops``, ``model.json``, ``model.png``.

    Uses the block's recording (XDF) when there is one, else its in-memory EEG. ``labels``:
    ``"truth"`` (the synthetic subject's ``error``/``correct`` markers) or ``"scripted"``
    (the session's ``scripted-error``/``scripted-correct`` labels, for a person).
    ``settings``: see :func:`calibrate_raw`.
    """
    from app.session.core import SCRIPTED_CORRECT, SCRIPTED_ERROR
    from decoder.jsonio import write_json
    from decoder.persistence import save_model

    if labels not in ("truth", "scripted"):
        raise UserError(f"labels must be truth or scripted, got {labels!r}")
    source = "in-memory block"
    raw = result.raw
    error_marker, correct_marker = ERROR_LABEL, CORRECT_LABEL
    if result.recording is not None and result.recording.is_file():
        from decoder.readers import read_recording

        raw = read_recording(result.recording, eeg_stream=eeg_stream)
        source = str(result.recording)
        if labels == "scripted":
            error_marker, correct_marker = SCRIPTED_ERROR, SCRIPTED_CORRECT
    if raw is None:
        raise UserError("the calibration block recorded no EEG: check the EEG stream")
    model, report = calibrate_raw(
        raw,
        source,
        error_marker,
        correct_marker,
        figure=out / "model.png",
        settings=settings,
    )
    path = save_model(model, out / "model.skops")
    write_json(report, out / "model.json")
    return path, report


def calibrate_raw(
    raw: Any,
    source: str,
    error_marker: str = ERROR_LABEL,
    correct_marker: str = CORRECT_LABEL,
    figure: Path | None = None,
    settings: DecoderConfig | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Calibrate on one block's ``Raw``; the report says what it was calibrated on.

    With ``figure``, the calibration report ``errp-irl calibrate`` draws (ERP, ROC, confusion
    matrix) is written there too. ``settings``: the session config's ``[decoder]`` (band-pass,
    epoch window, label rotations of the significance test; unset keys: the decoder's
    defaults, see :meth:`app.config.DecoderConfig.calibration_settings`).
    """
    from decoder.calibration import calibrate

    chain = (settings or DecoderConfig()).calibration_settings()
    model, report = calibrate([raw], error_marker, correct_marker, names=[source], **chain)
    if figure is not None:
        from decoder.report import write_report

        report["report"] = str(write_report(report, figure, title="calibration block"))
    report.pop("_erp", None)
    report["calibrated_on"] = source
    return model, report
