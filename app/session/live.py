"""Putting a live session together: streams, decoder, recorder, runner, GUI, session folder.

:func:`run_session` runs one session (calibration or online) against whatever EEG stream the
config names and writes its folder::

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.demonstrations import Demonstration, load_trajectory
from agent.gridworld import GridWorld
from app.clock import StreamClock
from app.config import SessionConfig
from app.errors import UserError
from app.session.core import Pacing, SessionCore
from app.session.decoding import DecoderService
from app.session.live_source import LiveErrPSource
from app.session.planners import CalibrationPlanner, OnlineIRLPlanner, Planner
from app.session.runner import EventLog, SessionRunner, open_truth_inlet
from app.session.summary import build_summary, plot_session, write_summary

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


class SessionStreams:
    """The session's own LSL side: moves/agent outlets and the ErrP inlet (one per process).

    Kept across the calibration and online phases of the demo so that listeners (the
    synthetic subject, LabRecorder) see one moves stream for the whole run.
    """

    def __init__(self, config: SessionConfig, clock: StreamClock, world: GridWorld) -> None:
        s = config.streams
        self.source = LiveErrPSource(
            clock,
            world,
            moves_stream=s.moves(),
            errp_stream=s.errp(),
            agent_stream=s.agent(),
            labels_stream=s.labels(),
            source_id=s.prefix,
            decision_timeout=config.decoder.decision_timeout,
        )
        self.next_move_id = 0


def _open_feed(config: SessionConfig, clock: StreamClock):
    """Resolve the EEG stream through the acquisition thread and wrap it as a feed."""
    from app.acquisition import StreamReceiver
    from app.session.feeds import ReceiverFeed

    receiver = StreamReceiver(
        name=config.streams.eeg,
        bufsize=60.0,
        timeout=config.streams.resolve_timeout,
        clock=clock,
    )
    receiver.connect()
    return receiver, ReceiverFeed(receiver, clock)


def _start_recorder(path: Path, names: list[str], timeout: float):
    """Record the named streams to ``path`` (XDF) with the streams issue's recorder.

    Returns ``None`` (and logs a warning) when the recorder is not available.
    """
    try:
        from app.recorder import Recorder
    except ImportError:
        logger.warning("app.recorder is not available: the session is not recorded")
        return None
    recorder = Recorder(path, names=names).start()
    # Every stream must be in the file before the first move is shown.
    if not recorder.wait_for_streams(len(names), timeout):
        missing = sorted(set(names) - {s.name for s in recorder.streams.values()})
        recorder.stop()
        raise UserError(
            f"the recorder did not find the streams {', '.join(missing)} within {timeout:g} s"
        )
    return recorder


def run_session(
    config: SessionConfig,
    *,
    mode: str,
    out: Path,
    clock: StreamClock,
    streams: SessionStreams,
    model: Any | None = None,
    truth_stream: str | None = None,
    gui: bool = False,
    rng: np.random.Generator,
    max_timeline_seconds: float | None = None,
    window: Any | None = None,
    on_start: Any | None = None,
    max_moves: int | None = None,
    wait_for_start: bool = False,
) -> SessionResult:
    """Run one live session to its end and write its folder.

    Parameters
    ----------
    config : SessionConfig
    mode : {"calibration", "online"}
    out : Path
        Session folder (created).
    clock : StreamClock
        Session timeline (shared with the synthetic subject in the demo).
    streams : SessionStreams
        The session's outlets (see :class:`SessionStreams`).
    model : decoder.model.ErrPModel, optional
        Required online; in calibration, decisions are made (and logged) only when given.
    truth_stream : str, optional
        The synthetic subject's ground-truth stream (``None``: a person).
    gui : bool
        Show the session window (Qt main loop in this thread, session in a worker).
    rng : numpy.random.Generator
        The agent's / the script's randomness.
    max_timeline_seconds : float, optional
        End the session (moves still pending count as undecoded) after this long.
    window : app.gui.window.SessionWindow, optional
        Reuse this window (the demo shows both of its phases in one).
    on_start : callable, optional
        Called just before the first move.
    max_moves : int, optional
        End after this many moves (their decisions still come in).
    wait_for_start : bool
        With ``gui``: the first move waits for the Start button.
    """
    if mode == "online" and model is None:
        raise UserError("an online session needs a decoder model: pass --model FILE.skops")
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({**config.to_dict(), "mode": mode}, indent=2))
    world = GridWorld()
    demo = load_demonstration(config, world)
    threshold = float(model.threshold) if model is not None else 0.5
    window_end = float(model.epochs.tmax) if model is not None else 0.8
    pacing = Pacing(
        move_interval=config.pacing.move_interval,
        window_end=window_end,
        decision_timeout=config.decoder.decision_timeout,
        iteration_pause=config.pacing.iteration_pause,
        lead_in=config.pacing.lead_in,
        expect_decisions=model is not None,
    )
    planner = make_planner(config, mode, world, demo, rng, threshold)
    source = streams.source
    log = EventLog(out / "agent_log.jsonl", source)
    core = SessionCore(
        world,
        planner,
        pacing,
        source.send,
        mode=mode,
        demonstration=list(demo.pairs),
        log=log,
        first_move_id=streams.next_move_id,
        send_label=source.send_label if mode == "calibration" else None,
        max_moves=max_moves,
        threshold=threshold,
    )
    from app.session.feeds import BlockCapture, ReceiverFeed

    receiver, feed = _open_feed(config, clock)
    capture = BlockCapture(ReceiverFeed(receiver, clock)) if mode == "calibration" else None
    decoder = None
    recorder = None
    truth = None
    recording = out / "recording.xdf" if config.record else None
    try:
        if model is not None:
            decoder = DecoderService(
                model,
                feed,
                clock,
                moves_stream=config.streams.moves(),
                errp_stream=config.streams.errp(),
                source_id=config.streams.prefix,
                decision_timeout=config.decoder.decision_timeout,
                on_event=log,
            )
        if recording is not None:
            # Started before the decoder, so the file holds every sample the decoder saw.
            names = [config.streams.eeg, config.streams.moves(), config.streams.agent()]
            if mode == "calibration":
                names.append(config.streams.labels())
            if truth_stream:
                names.append(truth_stream)
            if decoder is not None:
                names.append(config.streams.errp())
            recorder = _start_recorder(recording, names, config.streams.resolve_timeout)
        if decoder is not None:
            decoder.connect(config.streams.resolve_timeout)
            decoder.start()
            source.connect(config.streams.resolve_timeout)
        if truth_stream:
            truth = open_truth_inlet(truth_stream, config.streams.resolve_timeout)
        runner = SessionRunner(
            core,
            source,
            clock,
            decoder=decoder,
            feed=feed,
            truth=truth,
            capture=capture,
            scope_channels=tuple(config.montage.scope),
        )
        # Everything built so far lives for the whole session: keep the garbage collector
        # from rescanning it (a full collection would stall decisions by tens of ms).
        gc.collect()
        gc.freeze()
        wall0 = time.perf_counter()
        if on_start is not None:
            on_start()
        if gui:
            _run_with_gui(runner, window, max_timeline_seconds, wait_for_start)
        else:
            runner.run(max_timeline_seconds)
        wall = time.perf_counter() - wall0
    finally:
        gc.unfreeze()
        streams.next_move_id = core.next_move_id
        if decoder is not None:
            decoder.stop()
        if recorder is not None:
            recorder.stop()
        raw = None
        if capture is not None and core.records():
            raw = capture.to_raw(calibration_events(core))
        receiver.disconnect()
        source.disconnect()
        if truth is not None:
            # Closed before the subject's outlet goes: no "transmission broke off" from liblsl.
            truth.close()
        log.close()
    extra: dict[str, Any] = {"trajectory": config.task.trajectory}
    if decoder is not None and decoder.decision_cost_ms:
        extra["decision_compute_ms_p50"] = float(np.percentile(decoder.decision_cost_ms, 50))
    summary = build_summary(
        core, threshold=threshold, clock_speed=clock.speed, wall_seconds=wall, extra=extra
    )
    write_summary(out / "summary.json", summary)
    plot_session(core, out / "session.png", threshold)
    if recorder is None:
        recording = None
    return SessionResult(summary, out, recording, core, raw)


def calibration_events(core: SessionCore) -> list[tuple[float, str]]:
    """``(marker time, "error"|"correct")`` per move: the subject's truth when known, else the
    script's label."""
    from app.markers import CORRECT_LABEL, ERROR_LABEL

    out = []
    for r in core.records():
        err = r.truth if r.truth is not None else r.scripted_error
        if err is not None:
            out.append((r.marker_time, ERROR_LABEL if err else CORRECT_LABEL))
    return out


def _run_with_gui(
    runner: SessionRunner,
    window: Any | None,
    max_timeline_seconds: float | None,
    wait_for_start: bool = False,
) -> None:
    """Session in a worker thread, Qt in this one; returns when the session ends.

    With ``wait_for_start`` the first move waits for the window's Start button (a person
    gets ready first); closing the window stops the session.
    """
    from PySide6 import QtCore

    from app.gui.window import SessionWindow, ensure_app

    app = ensure_app()
    started = {"yes": False}

    def start() -> None:
        if not started["yes"]:
            started["yes"] = True
            runner.start_thread(max_timeline_seconds)

    win = window
    if win is None:
        win = SessionWindow(runner.snapshot)
        win.show()
    win.set_provider(
        runner.snapshot, on_start=start, on_pause=runner.pause, on_stop=runner.request_stop
    )
    if wait_for_start:
        runner.core.message = "press Start when the participant is ready"
    else:
        start()
    loop = QtCore.QEventLoop()
    timer = QtCore.QTimer()
    timer.setInterval(100)

    def check() -> None:
        if not win.isVisible() and runner.running:
            runner.request_stop()  # the window was closed: end cleanly
        if started["yes"] and not runner.running:
            win.refresh()
            loop.quit()
        elif not started["yes"] and not win.isVisible():
            loop.quit()

    timer.timeout.connect(check)
    timer.start()
    loop.exec()
    timer.stop()
    app.processEvents()
    if not started["yes"]:
        raise UserError("the session window was closed before Start was pressed")
    runner.join()
