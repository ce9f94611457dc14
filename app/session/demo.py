"""The one-command demo: synthetic subject in closed loop, calibration block, online IRL.

Everything runs on one :class:`~app.clock.StreamClock` shared by the synthetic subject and
the session, so ``--fast`` compresses the whole loop without changing any waveform or
latency in stream time (an ErrP still peaks 250 ms after its move, a move still lasts 1.5 s).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from agent.gridworld import GridWorld
from app.clock import StreamClock
from app.config import SessionConfig
from app.errors import UserError
from app.markers import CORRECT_LABEL, ERROR_LABEL
from app.session.live import SessionStreams, run_session
from app.session.summary import write_summary

logger = logging.getLogger(__name__)

#: Timeline speed of ``--fast``.
FAST_SPEED = 4.0


def calibrate_block(
    result: Any, eeg_stream: str, out: Path, *, labels: str = "truth"
) -> tuple[Path, dict[str, Any]]:
    """Calibrate a decoder on a block: ``out/model.skops``, ``model.json``, ``model.png``.

    Uses the block's recording (XDF) when there is one, else its in-memory EEG. ``labels``:
    ``"truth"`` (the synthetic subject's ``error``/``correct`` markers) or ``"scripted"``
    (the session's ``scripted-error``/``scripted-correct`` labels, for a person).
    """
    from app.session.core import SCRIPTED_CORRECT, SCRIPTED_ERROR
    from decoder.calibration import calibrate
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
    model, report = calibrate([raw], error_marker, correct_marker, names=[source])
    from decoder.report import write_report

    # The calibration report errp-irl calibrate writes: ERP, ROC, confusion matrix.
    report["report"] = str(write_report(report, out / "model.png", title="calibration block"))
    report.pop("_erp", None)
    report["calibrated_on"] = source
    path = save_model(model, out / "model.skops")
    (out / "model.json").write_text(json.dumps(report, indent=2, default=_jsonable) + "\n")
    return path, report


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def run_demo(
    config: SessionConfig,
    *,
    out: Path,
    speed: float = 1.0,
    gui: bool = False,
    n_channels: int = 32,
    snr: float = 1.0,
    subject_kill: tuple[float, float] | None = None,
    screenshot: Path | None = None,
) -> dict[str, Any]:
    """Run the demo and return its summary (also written to ``out/summary.json``).

    Parameters
    ----------
    config : SessionConfig
        Stream prefix, task, pacing, IRL settings, seed (``config.streams.eeg`` is ignored:
        the subject's stream is ``{prefix}-synth``).
    out : Path
        Demo folder: ``calibration/``, ``model.skops``, ``model.json``, ``online/``,
        ``summary.json``.
    speed : float
        Timeline speed shared by the subject and the session (``--fast``: 4).
    gui : bool
        Show the session window.
    n_channels, snr : int, float
        Synthetic cap size and ErrP amplitude scale.
    screenshot : Path, optional
        With ``gui``: save the window as PNG at the end of the online phase.
    subject_kill : (float, float), optional
        Test hook: stop the subject this many timeline seconds into the online phase and
        start it again after the second value (the stream-loss drill).
    """
    from app.synth.subject import SyntheticSubject

    wall0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(config.seed)
    clock = StreamClock(speed)
    eeg_name = f"{config.streams.prefix}-synth"
    from dataclasses import replace

    config = replace(config, streams=replace(config.streams, eeg=eeg_name))
    world = GridWorld()
    streams = SessionStreams(config, clock, world)
    subject_seed = int(rng.integers(2**31))

    def make_subject() -> SyntheticSubject:
        return SyntheticSubject(
            np.random.default_rng(subject_seed),
            name=eeg_name,
            n_channels=n_channels,
            clock=clock,
            moves_stream=config.streams.moves(),
            trajectory=config.task.trajectory,
            # Small chunks: a window's last sample reaches the decoder within a few ms
            # of timeline time even on the accelerated clock.
            chunk_seconds=min(0.02, 0.008 / speed),
            source_id=f"{config.streams.prefix}-synth-eeg",
            snr=snr,
        )

    subject = make_subject().start()
    window = None
    try:
        if not subject.connected_to_agent.wait(config.streams.resolve_timeout):
            raise UserError("the synthetic subject did not find the session's moves stream")
        if gui:
            from app.gui.window import SessionWindow, ensure_app

            ensure_app()
            window = SessionWindow(None)
            window.show()
        calib = run_session(
            config,
            mode="calibration",
            out=out / "calibration",
            clock=clock,
            streams=streams,
            truth_stream=subject.truth_name,
            gui=gui,
            window=window,
            rng=np.random.default_rng(int(rng.integers(2**31))),
        )
        t_cal = time.perf_counter()
        if window is not None:
            window.status_label.setText("calibrating the decoder on the recorded block…")
            window.repaint()
        model_path, report = calibrate_block(calib, eeg_name, out)
        from decoder.persistence import load_model

        model = load_model(model_path)  # what a later session would load
        source = report["calibrated_on"]
        calibration_seconds = time.perf_counter() - t_cal
        logger.info("calibrated on %s: CV AUC %.3f", source, report.get("auc", float("nan")))
        killer = None
        if subject_kill is not None:
            killer = _SubjectKiller(subject, make_subject, clock, *subject_kill)
        online = run_session(
            config,
            mode="online",
            out=out / "online",
            clock=clock,
            streams=streams,
            model=model,
            truth_stream=subject.truth_name,
            gui=gui,
            window=window,
            rng=np.random.default_rng(int(rng.integers(2**31))),
            on_start=killer.start if killer is not None else None,
        )
        if killer is not None:
            subject = killer.join()
        if window is not None and screenshot is not None:
            window.grab().save(str(screenshot))
        if window is not None and screenshot is None and interactive_display():
            _wait_for_close(window)
    finally:
        subject.stop()
        if window is not None:
            window.close()
    summary = dict(online.summary)
    summary["calibration"] = {
        "moves": calib.summary["moves"],
        "truth_errors": calib.summary["truth_errors"],
        "cv_auc": report.get("auc"),
        "cv_auc_ci95": report.get("auc_ci95"),
        "cv_balanced_accuracy": report.get("balanced_accuracy"),
        "classifier": report.get("classifier"),
        "calibrated_on": source,
        "calibration_seconds": calibration_seconds,
        "recording": str(calib.recording) if calib.recording else None,
    }
    summary["online_recording"] = str(online.recording) if online.recording else None
    summary["demo_wall_seconds"] = time.perf_counter() - wall0
    summary["synthetic_subject"] = {"channels": n_channels, "snr": snr, "sfreq": 512.0}
    write_summary(out / "summary.json", summary)
    return summary


def interactive_display() -> bool:
    """Whether a window can be seen (not an offscreen Qt platform)."""
    import os

    return os.environ.get("QT_QPA_PLATFORM", "") not in ("offscreen", "minimal")


def _wait_for_close(window: Any) -> None:
    """Keep the final state on screen until the user closes the window."""
    from PySide6 import QtCore

    window.timer.stop()  # the session is over: freeze its last picture
    window.status_label.setText(window.status_label.text() + " — close the window to exit")
    loop = QtCore.QEventLoop()
    timer = QtCore.QTimer()
    timer.setInterval(200)
    timer.timeout.connect(lambda: None if window.isVisible() else loop.quit())
    timer.start()
    loop.exec()
    timer.stop()


class _SubjectKiller:
    """Stops the synthetic subject mid-session and starts a new one later (loss drill)."""

    def __init__(self, subject, factory, clock: StreamClock, after: float, down: float) -> None:
        import threading

        self.subject = subject
        self.factory = factory
        self.clock = clock
        self.after = after
        self.down = down
        self.events: list[tuple[str, float]] = []
        self._thread = threading.Thread(target=self._run, name="subject-killer", daemon=True)

    def start(self) -> None:
        self._t0 = self.clock.now()
        self._thread.start()

    def _run(self) -> None:
        self.clock.sleep_until(self._t0 + self.after)
        self.subject.stop()
        self.events.append(("killed", self.clock.now()))
        self.clock.sleep(self.down)
        self.subject = self.factory().start()
        self.events.append(("restarted", self.clock.now()))

    def join(self):
        self._thread.join()
        return self.subject
