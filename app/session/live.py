"""Putting a live session together: EEG source, decoder, recorder, loop, runner, folder.

:func:`run_session` runs one session (calibration or online) against the EEG stream the
config names (or an in-process source: the demo's simulated subject) and writes its folder,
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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.demonstrations import Demonstration, load_trajectory
from agent.gridworld import GridWorld
from app import signals
from app.config import SessionConfig
from app.errors import UserError
from app.session.core import Pacing, SessionCore
from app.session.eeg import BlockCapture
from app.session.folder import SessionFolder
from app.session.loop import SessionLoop
from app.session.planners import CalibrationPlanner, OnlineIRLPlanner, Planner
from app.session.ports import ErrPStreamDecisions, NoDecisions, SessionOutlets, TruthInlet
from app.session.runner import EventLog, RecordingFailed, SessionRunner
from app.session.summary import build_summary, plot_session, write_summary
from app.streams.clock import StreamClock

logger = logging.getLogger(__name__)


@dataclass
class SessionResult:
    """What a finished session left behind."""

    summary: dict[str, Any]
    out: Path
    recording: Path | None
    core: SessionCore
    raw: Any | None = None  # calibration: the block's EEG with class labels (mne Raw)


def load_demonstration(config: SessionConfig, world: GridWorld) -> Demonstration:
    """The configured demonstrated trajectory."""
    path = config.task.trajectories_file or None
    return load_trajectory(config.task.trajectory, world, path)


def decoder_belief(model: Any | None):
    """What the online agent is told about its decoder.

    The model file's operating point (``metrics["operating_point"]``, lower ends of its 95 %
    intervals, :meth:`agent.decoder_belief.DecoderBelief.from_operating_point`); a model
    without one gets the agent's default belief at the model's threshold.
    """
    from agent.decoder_belief import DecoderBelief
    from agent.online import DEFAULT_BELIEF

    metrics = getattr(model, "metrics", None) or {}
    op = metrics.get("operating_point") if isinstance(metrics, dict) else None
    if op:
        return DecoderBelief.from_operating_point(op)
    threshold = float(model.threshold) if model is not None else DEFAULT_BELIEF.threshold
    return replace(DEFAULT_BELIEF, threshold=threshold)


def watched_budget(config: SessionConfig) -> int:
    """Watched moves at most: ``irl.watched_budget``, and ``irl.budget_minutes`` of moves."""
    budget = config.irl.watched_budget
    if config.irl.budget_minutes > 0:
        per_move = config.pacing.move_interval
        budget = min(budget, max(1, int(config.irl.budget_minutes * 60.0 / per_move)))
    return budget


def make_planner(
    config: SessionConfig,
    mode: str,
    world: GridWorld,
    demo: Demonstration,
    rng: np.random.Generator,
    model: Any | None = None,
) -> Planner:
    """Calibration script or online IRL agent, as configured."""
    if mode == "calibration":
        return CalibrationPlanner(
            world, list(demo.pairs), config.task.calibration_moves, config.task.error_rate, rng
        )
    from agent.online import OnlineIRL

    irl_cfg = config.irl
    irl = OnlineIRL(
        world,
        [demo],
        belief=decoder_belief(model),
        prior=irl_cfg.prior,
        gamma=irl_cfg.gamma,
        epsilon=irl_cfg.epsilon,
        max_iterations=irl_cfg.max_iterations,
        # 0: the rule shared with the simulator (agent.online.rollout_cap: demo + 5).
        max_rollout_moves=irl_cfg.max_rollout_moves or None,
        watched_budget=watched_budget(config),
        algorithm=irl_cfg.algorithm,
        rng=rng,
    )
    return OnlineIRLPlanner(irl, irl_cfg.max_iterations)


def pacing_for(config: SessionConfig, model: Any | None) -> Pacing:
    """The session's timing: the config's pacing, the model's epoch window."""
    return Pacing(
        move_interval=config.pacing.move_interval,
        window_end=float(model.epochs.tmax) if model is not None else 0.8,
        decision_timeout=config.decoder.decision_timeout,
        iteration_pause=config.pacing.iteration_pause,
        lead_in=config.pacing.lead_in,
        expect_decisions=model is not None,
    )


def make_core(
    config: SessionConfig,
    mode: str,
    model: Any | None,
    rng: np.random.Generator,
    *,
    log: Callable[[dict], None] | None = None,
    first_move_id: int = 0,
    max_moves: int | None = None,
) -> SessionCore:
    """The session core of one block (calibration script or online IRL), as configured."""
    world = GridWorld()
    demo = load_demonstration(config, world)
    threshold = float(model.threshold) if model is not None else 0.5
    return SessionCore(
        world,
        make_planner(config, mode, world, demo, rng, model),
        pacing_for(config, model),
        mode=mode,
        demonstration=list(demo.pairs),
        log=log,
        first_move_id=first_move_id,
        max_moves=max_moves,
        threshold=threshold,
    )


def make_decisions(
    config: SessionConfig,
    model: Any | None,
    eeg: Any,
    log: Callable[[dict], None] | None,
    own_errp: str | None = None,
):
    """The decision port: the in-process decoder, another process's ErrP stream (never the
    session's own outlet, source id ``own_errp``), or none."""
    from app.session.decoding import InProcessDecoder

    if model is None:
        return NoDecisions()
    if config.decoder.remote:
        return ErrPStreamDecisions(
            config.streams.errp(), config.streams.resolve_timeout, own_source_id=own_errp
        )
    return InProcessDecoder(
        model,
        eeg.ch_names,
        eeg.sfreq,
        stream=eeg.name,
        decision_timeout=config.decoder.decision_timeout,
        units=getattr(eeg, "units", None),
        on_event=log,
    )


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


def _resolved(port: Any) -> Any:
    """The ``pylsl.StreamInfo`` of the stream an inlet-backed port opened."""
    inlet = getattr(port, "inlet", None) or getattr(getattr(port, "receiver", None), "inlet", None)
    info = getattr(inlet, "stream_info", None)
    if info is None:
        raise UserError(f"the session's stream {getattr(port, 'name', port)!r} is not open")
    return info


def _untap(outlets: list[Any]) -> None:
    for outlet in outlets:
        outlet.untap()


def run_session(
    config: SessionConfig,
    *,
    mode: str,
    out: Path,
    clock: StreamClock,
    outlets: SessionOutlets,
    rng: np.random.Generator,
    model: Any | None = None,
    eeg: Any | None = None,
    subject: Any | None = None,
    truth_stream: str | None = None,
    max_timeline_seconds: float | None = None,
    drive: Callable[[SessionRunner], None] | None = None,
    on_start: Callable[[], None] | None = None,
    max_moves: int | None = None,
    participant: Any | None = None,
    overwrite: bool = False,
) -> SessionResult:
    """Run one live session to its end and write its folder (``summary.json`` always).

    Parameters
    ----------
    config : SessionConfig
    mode : {"calibration", "online"}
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
    eeg : EEGSource, optional
        Where EEG comes from; default: the LSL stream ``config.streams.eeg``.
    subject : app.session.eeg.SimulatedEEG, optional
        The in-process synthetic subject: EEG source, move watcher and truth source at once.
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
    if mode == "online" and model is None:
        raise UserError("an online session needs a decoder model: pass --model FILE.skops")
    # Refused now if it holds an earlier session; created only once the streams are found.
    folder = SessionFolder(out, overwrite=overwrite)
    out = folder.path
    log = EventLog(None, outlets)  # holds its lines until the folder exists
    core = make_core(
        config, mode, model, rng, log=log, first_move_id=outlets.next_move_id, max_moves=max_moves
    )
    own_eeg = eeg is None and subject is None
    if subject is not None:
        eeg = subject
    workers: list[tuple[str, Any]] = []
    truth = recorder = runner = decisions = None
    taps: list[Any] = []
    setup_ending = "failed"
    capture = checked = None
    recording = out / "recording.xdf" if config.record else None
    wall = None
    try:
        if own_eeg:
            eeg = open_receiver(config, clock)
            checked = montage_check(config, mode, eeg.receiver)
            if checked is not None:
                core.montage_check = checked.verdict()  # the console shows it
        workers.append(("acquisition", eeg))
        decisions = make_decisions(config, model, eeg, log, f"{outlets.session_id}-errp")
        if subject is not None:
            truth = subject
        elif truth_stream:
            truth = TruthInlet(truth_stream, config.streams.resolve_timeout)
        if mode == "calibration":
            capture = BlockCapture(eeg.ch_names, eeg.sfreq, eeg.name)
        # The streams are there: from here on the folder is this session's.
        folder.create()
        if checked is not None:
            (out / "check.json").write_text(
                json.dumps(checked.to_dict(), indent=2, default=str)
            )
        (out / "config.json").write_text(json.dumps({**config.to_dict(), "mode": mode}, indent=2))
        log.open(out / "agent_log.jsonl")
        if recording is not None:
            # Started before the first move, so the file holds every sample the decoder saw.
            # This process's own streams are written into it directly; only streams of other
            # processes (an amplifier's EEG, an external subject's truth) are subscribed to.
            local = outlets.outlets(
                labels=mode == "calibration", errp=model is not None and not config.decoder.remote
            )
            remote = []
            if subject is not None and subject.publisher is not None:
                local += [subject.publisher.eeg, subject.publisher.truth]
            else:
                remote.append(_resolved(eeg))
                if truth is not None:
                    remote.append(_resolved(truth))
            if config.decoder.remote and model is not None:
                remote.append(_resolved(decisions))
            try:
                recorder = _start_recorder(
                    recording, local, remote, config.streams.resolve_timeout, outlets.session_id
                )
            except UserError:
                setup_ending = "recording-failed"
                raise
            taps = local
            workers.append(("recording", recorder))
        presenter = None
        if participant is not None:
            presenter = participant_link(participant, core.world, clock, outlets, config)
        workers.append(("recording", log))  # the agent log is the session's record too
        loop = SessionLoop(
            core,
            eeg=eeg,
            decisions=decisions,
            outlets=outlets,
            truth=truth,
            watchers=[subject.see] if subject is not None else [],
            capture=capture,
            presenter=presenter,
        )
        runner = SessionRunner(
            loop,
            clock,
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
        outlets.next_move_id = core.next_move_id
        _untap(taps)
        recording_error, acquisition_error = _close_all(
            recorder, eeg if own_eeg else None, truth, decisions, log
        )
        core.release()  # the loop and its outlets go with their last reference, not at a GC
        if runner is None:
            # The start failed (a stream missing, the recorder could not find them): no
            # session happened, so no folder may look like one.
            folder.abandon()
        else:
            if not core.finished:  # an error before the first step
                core.abort(clock.now(), setup_ending)
            ending = runner.ending or core.ending
            if runner.recording_error is not None:
                recording_error = runner.recording_error
            if recording_error and ending not in ("failed", "interrupted"):
                ending = "recording-failed"
            if acquisition_error is not None and ending != "interrupted":
                ending = "failed"  # the EEG stream failed (came back with another shape...)
            extra: dict[str, Any] = {"trajectory": config.task.trajectory, "ending": ending}
            if acquisition_error is not None:
                extra["error"] = str(acquisition_error)
            if recording_error:
                extra["recording_error"] = recording_error
                extra["recording_failed_at_move"] = runner.failed_at_move
            link = getattr(runner.loop, "presenter", None)
            if link is not None:
                extra["display"] = link.summary()
            cost = getattr(runner.loop, "decisions", None)
            if cost is not None and getattr(cost, "decision_cost_ms", None):
                extra["decision_compute_ms_p50"] = float(
                    np.percentile(cost.decision_cost_ms, 50)
                )
            summary = build_summary(
                core,
                threshold=core.threshold,
                clock_speed=clock.speed,
                wall_seconds=wall,
                extra=extra,
            )
            write_summary(out / "summary.json", summary)
        if acquisition_error is not None:  # after the summary that says how it ended
            raise acquisition_error
    if recording_error and runner is not None:  # the session went well; its recording not
        raise RecordingFailed(f"{recording_error}: the recording so far stays readable")
    plot_session(core, out / "session.png", core.threshold)
    if recorder is None:
        recording = None
    raw = None
    if capture is not None and core.records():
        raw = capture.to_raw(calibration_events(core))
    return SessionResult(summary, out, recording, core, raw)


def montage_check(config: SessionConfig, mode: str, receiver: Any):
    """``errp-irl check`` on the session's EEG inlet; a failing montage stops a calibration.

    Judges the first ``check.seconds`` the session's own receiver gets (no second inlet).
    The caller writes it to ``OUT/check.json`` once the folder exists (a failed check in a
    calibration leaves no folder behind); an online session only warns (its model already
    knows its bad channels). ``check.ignore`` (``--ignore-check``) calibrates anyway.
    """
    if not config.check.seconds:
        return None
    from app.session.signal_check import check_receiver

    logger.info("checking the montage on %r for %g s…", config.streams.eeg, config.check.seconds)
    result = check_receiver(receiver, config.check.seconds)
    for line in result.table().splitlines():
        logger.info("check: %s", line)
    if result.passed:
        return result
    problems = "; ".join(result.problems)
    if mode == "calibration" and not config.check.ignore:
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


def calibration_events(core: SessionCore) -> list[tuple[float, str]]:
    """``(marker time, "error"|"correct")`` per move: the subject's truth when known, else the
    script's label."""
    from app.streams.markers import CORRECT_LABEL, ERROR_LABEL

    out = []
    for r in core.records():
        err = r.truth if r.truth is not None else r.scripted_error
        if err is not None:
            out.append((r.marker_time, ERROR_LABEL if err else CORRECT_LABEL))
    return out
