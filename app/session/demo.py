"""The one-command demo: synthetic subject in closed loop, calibration block, online IRL.

The subject is the synthetic one, or the recorded subject (:mod:`app.synth.recorded`: real
labelled epochs played into real background EEG, its calibration pool in the calibration
block and its online pool in the online session).

The subject lives in this process and is joined to the session loop by method calls (it sees
each move, its EEG is read up to each step's time); its EEG and truth are still published on
LSL, with every session stream, so LabRecorder and the session's recorder hear everything.
Everything runs on one :class:`~app.streams.clock.StreamClock`, so ``--fast`` compresses the
whole loop without changing any waveform or latency in stream time (an ErrP still peaks
250 ms after its move, a move still lasts 1.5 s).
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from app import signals
from app.config import SYNTHETIC, SessionConfig
from app.session.assembly import (
    BlockRun,
    calibrate_then_online,
    online_only,
    untrained_decoder,
)
from app.session.calibration import calibrate_block
from app.session.display import ParticipantPort
from app.session.eeg import SimulatedEEG
from app.session.folder import SessionFolder
from app.session.live import run_session
from app.session.ports import SessionOutlets
from app.session.runner import SessionRunner
from app.session.state import Ending, Mode
from app.session.summary import SessionSummary, write_summary
from app.streams.clock import StreamClock

logger = logging.getLogger(__name__)

#: Timeline speed of ``--fast``.
FAST_SPEED = 4.0


class DemoView(Protocol):
    """How the demo is shown: :class:`app.gui.qt_loop.DemoWindow`, or headless."""

    #: The participant's window (``None``: the console only, or no window at all).
    participant: ParticipantPort | None

    def drive(self, runner: SessionRunner) -> None: ...

    def say(self, text: str) -> None: ...

    def finish(self) -> None: ...

    def close(self) -> None: ...


class Headless:
    """No window: the runner runs in this thread, messages go to the log."""

    participant = None

    def drive(self, runner: SessionRunner) -> None:
        runner.run()

    def say(self, text: str) -> None:
        logger.info(text)

    def finish(self) -> None:
        return None

    def close(self) -> None:
        return None


# To its summary.json, a stop by signal is not cut short by the forced exit (bounded apart).
@signals.essential()
def run_demo(
    config: SessionConfig,
    *,
    out: Path,
    speed: float = 1.0,
    view: DemoView | None = None,
    n_channels: int = SYNTHETIC.channels,
    snr: float = SYNTHETIC.snr,
    overwrite: bool = False,
    person: Any = None,
) -> SessionSummary:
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
        Timeline speed (``--fast``: 4).
    view : DemoView, optional
        The window (default: headless).
    n_channels, snr : int, float
        Synthetic cap size and ErrP amplitude scale.
    overwrite : bool
        Replace a demo folder that already holds files (else refused).
    person : app.synth.recorded.RecordedSubject, optional
        The subject instead of a synthetic one (``n_channels`` and ``snr`` are then unused):
        real recorded epochs in real background EEG, its calibration pool in the calibration
        block and its online pool in the online session.
    """
    from app.synth.person import SimulatedSubject
    from app.synth.subject import SubjectPublisher
    from decoder.persistence import load_model

    view = view or Headless()
    wall0 = time.perf_counter()
    folder = SessionFolder(out, overwrite=overwrite)  # an earlier demo is never overwritten
    clock = StreamClock(speed)  # refuses an unusable speed before the folder exists
    out = folder.create()
    rng = np.random.default_rng(config.seed)
    eeg_name = f"{config.streams.prefix}-synth"
    config = replace(config, streams=replace(config.streams, eeg=eeg_name))
    outlets = SessionOutlets.from_config(config.streams)
    person_seed = int(rng.integers(2**31))  # drawn either way: the same seeds follow
    recorded = person is not None
    if recorded:
        person.t0 = clock.now()
    else:
        person = SimulatedSubject(
            np.random.default_rng(person_seed),
            n_channels=n_channels,
            trajectory=config.task.trajectory,
            trajectories_file=config.task.trajectories_file,
            t0=clock.now(),
            snr=snr,
        )
    publisher = SubjectPublisher(
        eeg_name, person.ch_names, person.sfreq, f"{config.streams.prefix}-synth-eeg"
    )
    subject = SimulatedEEG(person, publisher)
    phase = Mode.CALIBRATION

    def run_block(mode: Mode, model: Any | None) -> BlockRun:
        nonlocal phase
        phase = mode
        if recorded:
            person.use_pool("calibration" if mode == Mode.CALIBRATION else "online")
        return run_session(
            config,
            mode=mode,
            out=out / str(mode),
            clock=clock,
            outlets=outlets,
            subject=subject,
            model=model,
            drive=view.drive,
            participant=view.participant,
            rng=np.random.default_rng(int(rng.integers(2**31))),
        )

    def calibrate(block: BlockRun) -> tuple[Any, dict[str, Any]]:
        view.say("calibrating the decoder on the recorded block…")
        model_path, report = calibrate_block(block, eeg_name, out, settings=config.decoder)
        logger.info("calibrated on %s: CV AUC %.3f", report["calibrated_on"], report["auc"])
        return load_model(model_path), report  # what a later session would load

    try:
        if config.task.calibration_moves == 0:  # the decoder learns in the session
            view.say("no calibration block: the decoder learns from the session itself")
            blocks = online_only(run_block, untrained_decoder(config, subject))
        else:
            blocks = calibrate_then_online(run_block, calibrate)
        # The demo is complete: Ctrl-C on its last picture just closes the window.
        with contextlib.suppress(KeyboardInterrupt):
            view.finish()
    except BaseException as exc:
        # Every ending leaves a summary.json saying how (each phase's own is in its folder).
        ending = Ending.INTERRUPTED if isinstance(exc, KeyboardInterrupt) else Ending.FAILED
        failed = SessionSummary(ending=ending, phase=phase, message=str(exc) or type(exc).__name__)
        failed.demo_wall_seconds = time.perf_counter() - wall0
        write_summary(out / "summary.json", failed)
        raise
    finally:
        view.close()
        outlets.close()
        publisher.close()
    summary = blocks.summary()
    summary.demo_wall_seconds = time.perf_counter() - wall0
    summary.describe_subject(person, recorded=recorded, n_channels=n_channels, snr=snr)
    write_summary(out / "summary.json", summary)
    return summary
