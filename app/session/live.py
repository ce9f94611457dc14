"""One block in real time: the assembled loop (:mod:`app.session.assembly`) on the session
clock, with the recorder, the runner and the session folder around it.

:func:`run_session` runs one block (calibration or online) against the EEG stream the
config names (or the demo's in-process simulated subject) and writes its folder,
``summary.json`` included whatever the ending::

    OUT/recording.xdf     every stream of the session (EEG, moves, truth, ErrP, agent events)
    OUT/agent_log.jsonl   moves, decisions, IRL iterations and status changes, one JSON a line
    OUT/session.png       P(error) per move, IRL convergence, decision latency
    OUT/summary.json      the figures (see :func:`app.session.summary.build_summary`)
    OUT/config.json       the effective configuration
"""

from __future__ import annotations

import gc
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from app import signals
from app.config import SessionConfig
from app.errors import UserError
from app.session.assembly import (
    BlockRun,
    Sources,
    assemble,
    calibration_events,
    untrained_decoder,
)
from app.session.decoding import InProcessDecoder
from app.session.eeg import SimulatedEEG
from app.session.event_log import EventLog
from app.session.folder import SessionFolder
from app.session.ports import ErrPStreamDecisions, SessionOutlets, TruthInlet
from app.session.runner import RecordingFailed, SessionRunner
from app.session.state import Ending, Mode
from app.session.summary import build_summary, plot_session, write_summary
from app.streams.clock import StreamClock

if TYPE_CHECKING:
    from app.session.eeg import ReceiverSource

logger = logging.getLogger(__name__)


def open_receiver(config: SessionConfig, clock: StreamClock):
    """Resolve the EEG stream through the acquisition thread; return it as an EEG source."""
    from app.session.eeg import ReceiverSource
    from app.streams.receivers import StreamReceiver

    receiver = StreamReceiver(
        name=config.streams.eeg,
        stype=config.streams.eeg_type,
        bufsize=60.0,
        timeout=config.streams.resolve_timeout,
        clock=clock,
    )
    receiver.connect()
    return ReceiverSource(receiver, clock)


def _start_recorder(
    path: Path, local: list[Any], remote: list[Any], timeout: float, session_id: str
):
    """Record to ``path`` (XDF): this process's ``local`` outlets by direct writes (taps),
    the ``remote`` streams of other processes (the resolved ``pylsl.StreamInfo`` of each
    inlet the session opened) through inlets bound to exactly those streams: another
    stream of the same name is never recorded. The file header lists them all
    (:mod:`decoder.session_streams`). Every one must be in the file before the first move."""
    from app.recording.recorder import Recorder

    recorder = Recorder(path, streams=remote, session_id=session_id)
    for outlet in local:
        outlet.tap(recorder)
    recorder.start()
    names = [o.name for o in local] + [i.name() for i in remote]
    if not recorder.wait_for_streams(len(names), timeout):
        recorded = sorted(r.name for r in recorder.streams.values())
        _untap(local)
        recorder.stop()
        raise UserError(
            f"the recorder found only {recorded} of {sorted(names)} within {timeout:g} s: "
            "check that every stream is running"
        )
    return recorder


def _resolved(port: ReceiverSource | TruthInlet | ErrPStreamDecisions, name: str) -> Any:
    """The ``pylsl.StreamInfo`` of the stream ``name`` an inlet-backed port opened."""
    info = port.stream_info
    if info is None:
        raise UserError(f"the session's stream {name!r} is not open")
    return info


def _untap(outlets: list[Any]) -> None:
    for outlet in outlets:
        outlet.untap()


#: The session folder's file of the decoder as it learnt in the session (co-adaptation).
REFIT_MODEL = "model-refit.skops"


# To its summary.json, a stop by signal is not cut short by the forced exit (bounded apart).
@signals.essential()
def run_session(
    config: SessionConfig,
    *,
    mode: Mode,
    out: Path,
    clock: StreamClock,
    outlets: SessionOutlets,
    rng: np.random.Generator,
    model: Any | None = None,
    subject: SimulatedEEG | None = None,
    truth_stream: str | None = None,
    max_timeline_seconds: float | None = None,
    drive: Callable[[SessionRunner], None] | None = None,
    on_start: Callable[[], None] | None = None,
    max_moves: int | None = None,
    participant: Any | None = None,
    overwrite: bool = False,
) -> BlockRun:
    """Run one block in real time to its end and write its folder (``summary.json`` always).

    Parameters
    ----------
    config : SessionConfig
    mode : Mode
        ``calibration`` or ``online``.
    out : Path
        Session folder: created once the streams are found, removed again if the start
        fails; ``{time}`` in it becomes the start time (:mod:`app.session.folder`).
    clock : StreamClock
        Session timeline (shared with the synthetic subject in the demo).
    outlets : SessionOutlets
        The session's outlets (kept across the demo's two phases).
    rng : numpy.random.Generator
        The agent's / the script's randomness.
    model : decoder.model.ErrPModel, optional
        Required online; in calibration, decisions are made (and logged) only when given.
    subject : app.session.eeg.SimulatedEEG, optional
        The in-process synthetic subject: EEG source, move watcher and truth source at once
        (default: the LSL stream ``config.streams.eeg``).
    truth_stream : str, optional
        Ground-truth stream of a synthetic subject in another process.
    max_timeline_seconds : float, optional
        End the session (``"time-limit"``) after this long.
    drive : callable, optional
        ``drive(runner)`` runs the session (the GUI: :func:`app.gui.qt_loop.drive_in_window`);
        default ``runner.run()``.
    on_start : callable, optional
        Called just before the first move.
    max_moves : int, optional
        End after this many moves (their decisions still come in).
    participant : app.session.display.ParticipantPort, optional
        The participant's window: each move's marker is stamped with the time its first
        frame was presented plus ``display.offset_ms`` (see :mod:`app.session.display`).
    overwrite : bool
        Replace a folder that already holds files (else refused before anything starts).
    """
    untrained = mode == Mode.ONLINE and model is None and config.task.calibration_moves == 0
    if mode == Mode.ONLINE and model is None and not untrained:
        raise UserError("an online session needs a decoder model: pass --model FILE.skops")
    # Refused now if it holds an earlier session; created only once the streams are found.
    folder = SessionFolder(out, overwrite=overwrite)
    out = folder.path
    log = EventLog(None, outlets)  # holds its lines until the folder exists
    own_eeg = subject is None
    eeg: Any = subject
    workers: list[tuple[str, Any]] = []
    truth = recorder = runner = block = None
    taps: list[Any] = []
    setup_ending = Ending.FAILED
    checked = None
    recording = out / "recording.xdf" if config.record else None
    wall = None
    try:
        if own_eeg:
            eeg = open_receiver(config, clock)
            checked = montage_check(config, mode, eeg.receiver)
        workers.append(("acquisition", eeg))
        if subject is not None:
            truth = subject
        elif truth_stream:
            truth = TruthInlet(truth_stream, config.streams.resolve_timeout)
        watchers = [subject.see] if subject is not None else []
        if untrained:  # no calibration block: the decoder learns in the session
            model = untrained_decoder(config, eeg)
        block = assemble(
            config,
            mode,
            model,
            rng,
            Sources(eeg, truth, watchers),
            log=log,
            outlets=outlets,
            first_move_id=outlets.next_move_id,
            max_moves=max_moves,
        )
        core = block.core
        if checked is not None:
            core.montage_check = checked.verdict()  # the console shows it
        # The streams are there: from here on the folder is this session's.
        folder.create()
        if checked is not None:
            (out / "check.json").write_text(json.dumps(checked.to_dict(), indent=2, default=str))
        (out / "config.json").write_text(json.dumps({**config.to_dict(), "mode": mode}, indent=2))
        log.open(out / "agent_log.jsonl")
        if recording is not None:
            # Started before the first move, so the file holds every sample the decoder saw.
            # This process's own streams are written into it directly; only streams of other
            # processes (an amplifier's EEG, an external subject's truth) are subscribed to.
            local = outlets.outlets(
                labels=mode == Mode.CALIBRATION,
                errp=model is not None and not config.decoder.remote,
            )
            remote = []
            if subject is not None and subject.publisher is not None:
                local += [subject.publisher.eeg, subject.publisher.truth]
            else:
                remote.append(_resolved(eeg, eeg.name))
                if truth is not None:
                    remote.append(_resolved(truth, truth_stream))
            if config.decoder.remote and model is not None:
                remote.append(_resolved(block.decisions, config.streams.errp()))
            try:
                recorder = _start_recorder(
                    recording, local, remote, config.streams.resolve_timeout, outlets.session_id
                )
            except UserError:
                setup_ending = Ending.RECORDING_FAILED
                raise
            taps = local
            workers.append(("recording", recorder))
        if participant is not None:
            block.loop.presenter = participant_link(participant, core.world, clock, outlets, config)
        workers.append(("recording", log))  # the agent log is the session's record too
        runner = SessionRunner(
            block.loop,
            clock,
            eeg,
            workers=workers,
            max_timeline_seconds=max_timeline_seconds,
            scope_channels=tuple(config.montage.scope),
            on_recording_failure=config.on_recording_failure,
        )
        # Everything built so far lives for the whole session: keep the garbage collector
        # from rescanning it (a full collection would stall decisions by tens of ms).
        gc.collect()
        gc.freeze()
        wall0 = time.perf_counter()
        if on_start is not None:
            on_start()
        # Ctrl-C / SIGTERM end the run at a step boundary (app.signals), never mid-step; the
        # summary below says "interrupted" and the signal is raised again afterwards.
        with signals.deferred():
            (drive or SessionRunner.run)(runner)
        wall = time.perf_counter() - wall0
    finally:
        gc.unfreeze()
        _untap(taps)
        decisions = block.decisions if block is not None else None
        recording_error, acquisition_error = _close_all(
            recorder, eeg if own_eeg else None, truth, decisions, log
        )
        if block is not None:
            outlets.next_move_id = block.core.next_move_id
            block.core.release()  # the loop's outlets go with their last reference, not a GC
        if runner is None:
            # The start failed (a stream missing, the recorder could not find them): no
            # session happened, so no folder may look like one.
            folder.abandon()
        else:
            core = block.core
            if not core.finished:  # an error before the first step
                core.abort(clock.now(), setup_ending)
            if runner.recording_error is not None:
                recording_error = runner.recording_error
            if recording_error and core.ending not in (Ending.FAILED, Ending.INTERRUPTED):
                core.end_as(clock.now(), Ending.RECORDING_FAILED)
            if acquisition_error is not None and core.ending != Ending.INTERRUPTED:
                # the EEG stream failed (came back with another shape...)
                core.end_as(clock.now(), Ending.FAILED, str(acquisition_error))
            summary = build_summary(core, clock_speed=clock.speed, wall_seconds=wall)
            summary.trajectory = config.task.trajectory
            summary.recording = str(recording) if recorder is not None else None
            if recording_error:
                summary.recording_error = recording_error
                summary.recording_failed_at_move = runner.failed_at_move
            if block.loop.presenter is not None:
                summary.display = block.loop.presenter.summary()
            if isinstance(decisions, InProcessDecoder) and decisions.decision_cost_ms:
                summary.decision_compute_ms_p50 = float(
                    np.percentile(decisions.decision_cost_ms, 50)
                )
            summary.score_drift = decisions.drift
            if isinstance(decisions, InProcessDecoder) and decisions.model is not model:
                # The decoder learnt in the session: its last model, for the next session.
                from decoder.persistence import save_model

                save_model(decisions.model, out / REFIT_MODEL)
            write_summary(out / "summary.json", summary)
        if acquisition_error is not None:  # after the summary that says how it ended
            raise acquisition_error
    if recording_error:  # the session went well; its recording not
        raise RecordingFailed(f"{recording_error}: the recording so far stays readable")
    plot_session(core, out / "session.png", core.threshold)
    raw = None
    if block.capture is not None and core.records():
        raw = block.capture.to_raw(calibration_events(core))
    return BlockRun(summary, core, raw, recording if recorder is not None else None, out)


def montage_check(config: SessionConfig, mode: Mode, receiver: Any):
    """``errp-irl check`` on the session's EEG inlet; a failing montage stops a calibration.

    Judges the first ``check.seconds`` the session's own receiver gets (no second inlet).
    The caller writes it to ``OUT/check.json`` once the folder exists (a failed check in a
    calibration leaves no folder behind); an online session only warns (its model already
    knows its bad channels). ``check.ignore`` (``--ignore-check``) calibrates anyway.
    """
    if not config.check.seconds:
        return None
    from app.analysis.signal_check import check_receiver

    logger.info("checking the montage on %r for %g s…", config.streams.eeg, config.check.seconds)
    result = check_receiver(receiver, config.check.seconds)
    for line in result.table().splitlines():
        logger.info("check: %s", line)
    if result.passed:
        return result
    problems = "; ".join(result.problems)
    if mode == Mode.CALIBRATION and not config.check.ignore:
        raise UserError(
            f"the montage check failed ({problems}): fix the electrodes and run again, or pass "
            "--ignore-check to calibrate anyway"
        )
    logger.warning("montage check failed (%s): continuing", problems)
    return result


def participant_link(participant: Any, world: Any, clock: StreamClock, outlets, config):
    """The session's link to the participant window (frame-locked marker times)."""
    from app.session.display import ParticipantLink

    participant.use_clock(clock.now)
    return ParticipantLink(
        participant,
        outlets.publish_marker,
        world.coords,
        lambda s, a: int(world.next_state[s, a]),
        offset_ms=config.display.offset_ms,
        start=participant.agent_cell,
    )


def _close_all(
    recorder: Any, receiver: Any, truth: Any, decisions: Any, log: EventLog
) -> tuple[str | None, BaseException | None]:
    """Stop what the session started; return the recorder's error (the file stays readable)
    and the acquisition's (raised once the summary is written)."""
    error = None
    if recorder is not None:
        try:
            recorder.stop()
        except Exception as exc:
            error = str(exc)
    for port in (truth, decisions):
        if isinstance(port, TruthInlet | ErrPStreamDecisions):
            port.close()
    log.close()
    acquisition = None
    if receiver is not None:
        try:
            receiver.receiver.disconnect()  # re-raises an acquisition error
        except Exception as exc:
            acquisition = exc
    return error, acquisition
