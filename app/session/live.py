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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.demonstrations import Demonstration, load_trajectory
from agent.gridworld import GridWorld
from app.config import SessionConfig
from app.errors import UserError
from app.session.core import Pacing, SessionCore
from app.session.eeg import BlockCapture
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


def make_planner(
    config: SessionConfig,
    mode: str,
    world: GridWorld,
    demo: Demonstration,
    rng: np.random.Generator,
    threshold: float = 0.5,
) -> Planner:
    """Calibration script or online IRL agent, as configured."""
    if mode == "calibration":
        return CalibrationPlanner(
            world, list(demo.pairs), config.task.calibration_moves, config.task.error_rate, rng
        )
    from agent.errp_feature import MajorityErrPFeature
    from agent.online import OnlineIRL

    irl_cfg = config.irl
    memory = MajorityErrPFeature(
        world.n_states, world.n_actions, prior=irl_cfg.prior, threshold=float(threshold)
    )
    # Every executed move costs the person 1.5 s: a rollout that wanders far beyond the
    # demonstration's length teaches little more than its first steps (simulated with a
    # 0.1/0.65 decoder: median 81 watched moves to converge at +5, 170 at 30).
    max_moves = irl_cfg.max_rollout_moves or len(demo.pairs) + 5
    irl = OnlineIRL(
        world,
        [demo],
        gamma=irl_cfg.gamma,
        epsilon=irl_cfg.epsilon,
        max_iterations=irl_cfg.max_iterations,
        max_rollout_moves=max_moves,
        memory=memory,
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
        make_planner(config, mode, world, demo, rng, threshold),
        pacing_for(config, model),
        mode=mode,
        demonstration=list(demo.pairs),
        log=log,
        first_move_id=first_move_id,
        max_moves=max_moves,
        threshold=threshold,
    )


def make_decisions(
    config: SessionConfig, model: Any | None, eeg: Any, log: Callable[[dict], None] | None
):
    """The decision port: the in-process decoder, another process's ErrP stream, or none."""
    from app.session.decoding import InProcessDecoder

    if model is None:
        return NoDecisions()
    if config.decoder.remote:
        return ErrPStreamDecisions(config.streams.errp(), config.streams.resolve_timeout)
    return InProcessDecoder(
        model,
        eeg.ch_names,
        eeg.sfreq,
        stream=eeg.name,
        decision_timeout=config.decoder.decision_timeout,
        on_event=log,
    )


def open_receiver(config: SessionConfig, clock: StreamClock):
    """Resolve the EEG stream through the acquisition thread; return it as an EEG source."""
    from app.session.eeg import ReceiverSource
    from app.streams.receivers import StreamReceiver

    receiver = StreamReceiver(
        name=config.streams.eeg,
        bufsize=60.0,
        timeout=config.streams.resolve_timeout,
        clock=clock,
    )
    receiver.connect()
    return ReceiverSource(receiver, clock)


def _start_recorder(path: Path, local: list[Any], remote: list[str], timeout: float):
    """Record to ``path`` (XDF): this process's ``local`` outlets by direct writes (taps),
    the ``remote`` streams of other processes through inlets. Every one must be in the file
    before the first move."""
    from app.recording.recorder import Recorder

    names = [o.name for o in local] + remote
    recorder = Recorder(path, names=names)
    for outlet in local:
        outlet.tap(recorder)
    recorder.start()
    if not recorder.wait_for_streams(len(names), timeout):
        recorded = sorted(r.name for r in recorder.streams.values())
        _untap(local)
        recorder.stop()
        raise UserError(
            f"the recorder found only {recorded} of {sorted(names)} within {timeout:g} s: "
            "check that every stream is running"
        )
    return recorder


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
) -> SessionResult:
    """Run one live session to its end and write its folder (``summary.json`` always).

    Parameters
    ----------
    config : SessionConfig
    mode : {"calibration", "online"}
    out : Path
        Session folder (created).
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
    """
    if mode == "online" and model is None:
        raise UserError("an online session needs a decoder model: pass --model FILE.skops")
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({**config.to_dict(), "mode": mode}, indent=2))
    log = EventLog(out / "agent_log.jsonl", outlets)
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
    capture = None
    recording = out / "recording.xdf" if config.record else None
    wall = None
    try:
        if own_eeg:
            eeg = open_receiver(config, clock)
        workers.append(("acquisition", eeg))
        decisions = make_decisions(config, model, eeg, log)
        if subject is not None:
            truth = subject
        elif truth_stream:
            truth = TruthInlet(truth_stream, config.streams.resolve_timeout)
        if mode == "calibration":
            capture = BlockCapture(eeg.ch_names, eeg.sfreq, eeg.name)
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
                remote.append(eeg.name)
                if truth_stream:
                    remote.append(truth_stream)
            if config.decoder.remote and model is not None:
                remote.append(config.streams.errp())
            try:
                recorder = _start_recorder(
                    recording, local, remote, config.streams.resolve_timeout
                )
            except UserError:
                setup_ending = "recording-failed"
                raise
            taps = local
            workers.append(("recording", recorder))
        loop = SessionLoop(
            core,
            eeg=eeg,
            decisions=decisions,
            outlets=outlets,
            truth=truth,
            watchers=[subject.see] if subject is not None else [],
            capture=capture,
        )
        runner = SessionRunner(
            loop,
            clock,
            workers=workers,
            max_timeline_seconds=max_timeline_seconds,
            scope_channels=tuple(config.montage.scope),
        )
        # Everything built so far lives for the whole session: keep the garbage collector
        # from rescanning it (a full collection would stall decisions by tens of ms).
        gc.collect()
        gc.freeze()
        wall0 = time.perf_counter()
        if on_start is not None:
            on_start()
        (drive or SessionRunner.run)(runner)
        wall = time.perf_counter() - wall0
    finally:
        gc.unfreeze()
        outlets.next_move_id = core.next_move_id
        if not core.finished:  # set-up failed, or an error before the first step
            core.abort(clock.now(), setup_ending)
        ending = runner.ending if runner is not None and runner.ending else core.ending
        _untap(taps)
        recording_error = _close_all(recorder, eeg if own_eeg else None, truth, decisions, log)
        core.release()  # the loop and its outlets go with their last reference, not at a GC
        if recording_error and ending not in ("failed", "interrupted"):
            ending = "recording-failed"
        extra: dict[str, Any] = {"trajectory": config.task.trajectory, "ending": ending}
        if recording_error:
            extra["recording_error"] = recording_error
        cost = getattr(getattr(runner, "loop", None), "decisions", None)
        if cost is not None and getattr(cost, "decision_cost_ms", None):
            extra["decision_compute_ms_p50"] = float(np.percentile(cost.decision_cost_ms, 50))
        summary = build_summary(
            core,
            threshold=core.threshold,
            clock_speed=clock.speed,
            wall_seconds=wall,
            extra=extra,
        )
        write_summary(out / "summary.json", summary)
    if recording_error:  # the session itself went well; its recording did not
        raise RecordingFailed(f"{recording_error}: the recording so far stays readable")
    plot_session(core, out / "session.png", core.threshold)
    if recorder is None:
        recording = None
    raw = None
    if capture is not None and core.records():
        raw = capture.to_raw(calibration_events(core))
    return SessionResult(summary, out, recording, core, raw)


def _close_all(
    recorder: Any, receiver: Any, truth: Any, decisions: Any, log: EventLog
) -> str | None:
    """Stop what the session started; return the recorder's error (the file stays readable)."""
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
    if receiver is not None:
        receiver.receiver.disconnect()  # re-raises an acquisition error
    return error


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
