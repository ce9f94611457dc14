"""The closed loop, declared once: every mode assembles its blocks here.

A block is one :class:`~app.session.core.SessionCore` (calibration script or online IRL) joined
by a :class:`~app.session.loop.SessionLoop` to its sources (EEG, ground truth, move
watchers), its decision port and its outlets. What differs between the modes is only which
sources and which clock::

    mode                  EEG source            truth / watchers      clock
    live session          LSL receiver          truth stream (if any) StreamClock + runner
    demo                  simulated subject     the subject           StreamClock + runner
    offline simulation    simulated subject     the subject           run_offline
    replay                the recording         -                     the recording's times

:func:`assemble` builds a block from one :class:`~app.config.SessionConfig`;
:func:`calibrate_then_online` is the one "calibration block, calibrate, online block"
driver (the demo, the offline simulation). The replay steps a recording's moves through the
same loop (:mod:`app.session.replay`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.demonstrations import Demonstration, load_trajectory
from agent.gridworld import GridWorld
from agent.settings import DEFAULT_THRESHOLD
from app.config import SessionConfig
from app.errors import UserError
from app.session.coadaptation import KEEP_EPOCHS, CoAdaptation
from app.session.core import Pacing, SessionCore
from app.session.eeg import BlockCapture
from app.session.loop import SessionLoop
from app.session.planners import CalibrationPlanner, OnlineIRLPlanner, Planner
from app.session.ports import (
    DecisionPort,
    EEGSource,
    ErrPStreamDecisions,
    NoDecisions,
    SessionOutlets,
    TruthSource,
)
from app.session.state import Mode
from app.session.summary import SessionSummary
from app.streams.markers import CORRECT_LABEL, ERROR_LABEL, MoveMarker


@dataclass(frozen=True)
class Sources:
    """Where a block's inputs come from: the one thing (with the clock) a mode chooses."""

    eeg: EEGSource | None
    truth: TruthSource | None = None
    watchers: Sequence[Callable[[MoveMarker, float], None]] = ()


@dataclass
class Block:
    """One assembled closed loop."""

    core: SessionCore
    decisions: DecisionPort
    loop: SessionLoop
    capture: BlockCapture | None  # a calibration block's EEG, kept to calibrate on


def load_demonstration(config: SessionConfig, world: GridWorld) -> Demonstration:
    """The configured demonstrated trajectory."""
    path = config.task.trajectories_file or None
    return load_trajectory(config.task.trajectory, world, path)


def untrained(model: Any) -> bool:
    """Whether a decoder model has no classifier yet (a session without calibration)."""
    return getattr(model, "pipeline", True) is None


def decoder_belief(model: Any | None, scores: bool = False):
    """What the online agent is told about its decoder: the prior of its session estimate.

    The model file's out-of-fold operating point weighted by its epoch counts
    (``metrics["operating_point"]``,
    :meth:`agent.decoder_belief.DecoderBelief.from_operating_point`); with ``scores``, also
    its score model (``metrics["score_model"]``), so decoded probabilities are the evidence.
    A model without an operating point gets the agent's default belief at its threshold.
    Whether the decoder is at chance is the session's own estimate's verdict, not this one's.
    """
    from agent.decoder_belief import DecoderBelief
    from agent.online import DEFAULT_BELIEF

    if model is None or untrained(model):  # no decodings until the session's first fit
        return DEFAULT_BELIEF
    metrics = model.metrics or {}
    op = metrics.get("operating_point")
    if op:
        score_model = metrics.get("score_model") if scores else None
        if scores and not score_model:
            raise UserError(
                "irl.evidence = scores needs a model with a score model: recalibrate with "
                "this version, or use irl.evidence = decisions"
            )
        return DecoderBelief.from_operating_point(op, score_model=score_model)
    return replace(DEFAULT_BELIEF, threshold=float(model.threshold))


def make_planner(
    config: SessionConfig,
    mode: Mode,
    world: GridWorld,
    demo: Demonstration,
    rng: np.random.Generator,
    model: Any | None = None,
) -> Planner:
    """Calibration script or online IRL agent, as configured."""
    if mode == Mode.CALIBRATION:
        return CalibrationPlanner(
            world,
            list(demo.pairs),
            config.task.calibration_moves,
            config.task.scripted_errors,
            rng,
        )
    from agent.online import OnlineIRL

    settings = config.irl.settings(config.pacing.move_interval)
    belief = decoder_belief(model, scores=config.irl.evidence == "scores")
    irl = OnlineIRL.from_settings(world, [demo], settings, belief=belief, rng=rng)
    return OnlineIRLPlanner(irl, settings.max_iterations)


def make_core(
    config: SessionConfig,
    mode: Mode,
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
    threshold = float(model.threshold) if model is not None else DEFAULT_THRESHOLD
    return SessionCore(
        world,
        make_planner(config, mode, world, demo, rng, model),
        Pacing.from_config(config, model),
        mode=Mode(mode),
        demonstration=list(demo.pairs),
        log=log,
        first_move_id=first_move_id,
        max_moves=max_moves,
        threshold=threshold,
    )


def make_decisions(
    config: SessionConfig,
    model: Any | None,
    eeg: EEGSource | None,
    log: Callable[[dict], None] | None,
    own_errp: str | None = None,
    keep_epochs: int = 0,
) -> DecisionPort:
    """The decision port: the in-process decoder, another process's ErrP stream (never the
    session's own outlet, source id ``own_errp``), or none."""
    from app.session.decoding import InProcessDecoder

    if model is None:
        return NoDecisions()
    if config.decoder.remote:
        return ErrPStreamDecisions(
            config.streams.errp(), config.streams.resolve_timeout, own_source_id=own_errp
        )
    if eeg is None:
        raise ValueError("an in-process decoder needs an EEG source")
    return InProcessDecoder(
        model,
        eeg.ch_names,
        eeg.sfreq,
        stream=eeg.name,
        decision_timeout=config.decoder.decision_timeout,
        units=eeg.units,
        on_event=log,
        keep_epochs=keep_epochs,
    )


def assemble(
    config: SessionConfig,
    mode: Mode,
    model: Any | None,
    rng: np.random.Generator,
    sources: Sources,
    *,
    log: Callable[[dict], None] | None = None,
    outlets: SessionOutlets | None = None,
    decisions_eeg: EEGSource | None = None,
    first_move_id: int = 0,
    max_moves: int | None = None,
    base_epochs: tuple[np.ndarray, np.ndarray] | None = None,
) -> Block:
    """One block of the closed loop, as ``config`` declares it.

    Parameters
    ----------
    config : SessionConfig
    mode : Mode
        ``calibration`` (scripted moves; its EEG is kept) or ``online`` (the IRL agent).
    model : decoder.model.ErrPModel, optional
        The decoder (``None``: no decisions, a first calibration block).
    rng : numpy.random.Generator
        The script's or the agent's randomness.
    sources : Sources
        EEG, ground truth and move watchers.
    log : callable, optional
        The agent log (:class:`app.session.event_log.EventLog`).
    outlets : SessionOutlets, optional
        The session's LSL outlets (``None`` offline).
    decisions_eeg : EEGSource, optional
        What the decoder reads instead of ``sources.eeg`` (a fault injected into it, while
        the subject still watches every move).
    first_move_id, max_moves : int
        Move numbering across blocks; stop after this many moves.
    base_epochs : (ndarray, ndarray), optional
        The calibration block's epochs and labels (``decoder.coadapt``: in every refit).

    The online block's in-process decoder learns in the session
    (:mod:`app.session.coadaptation`) when ``decoder.coadapt`` is on or the model is
    untrained (a session without a calibration block).
    """
    core = make_core(
        config, mode, model, rng, log=log, first_move_id=first_move_id, max_moves=max_moves
    )
    eeg = sources.eeg if decisions_eeg is None else decisions_eeg
    own = f"{outlets.session_id}-errp" if outlets is not None else None
    coadapt = (
        mode == Mode.ONLINE
        and model is not None
        and not config.decoder.remote
        and (config.decoder.coadapt or untrained(model))
    )
    keep = KEEP_EPOCHS if coadapt else 0
    decisions = make_decisions(config, model, eeg, log, own, keep_epochs=keep)
    if coadapt:
        scores = config.irl.evidence == "scores"
        learner = CoAdaptation(
            decisions, core.planner.irl, lambda m: decoder_belief(m, scores), base=base_epochs
        )
        core.after_iteration = learner.after_iteration
    capture = None
    if mode == Mode.CALIBRATION and eeg is not None:
        capture = BlockCapture(eeg.ch_names, eeg.sfreq, eeg.name)
    loop = SessionLoop(
        core,
        eeg=eeg,
        decisions=decisions,
        outlets=outlets,
        truth=sources.truth,
        watchers=sources.watchers,
        capture=capture,
    )
    return Block(core, decisions, loop, capture)


def calibration_events(core: SessionCore) -> list[tuple[float, str]]:
    """``(marker time, "error"|"correct")`` per move: the subject's truth when known, else the
    script's label."""
    out = []
    for r in core.records():
        err = r.truth if r.truth is not None else r.scripted_error
        if err is not None:
            out.append((r.marker_time, ERROR_LABEL if err else CORRECT_LABEL))
    return out


@dataclass
class BlockRun:
    """What one block left: its summary, its core, its EEG (calibration) and recording."""

    summary: SessionSummary
    core: SessionCore
    raw: Any | None = None  # calibration: the block's EEG with class labels (mne Raw)
    recording: Path | None = None  # its recording, when one was written
    out: Path | None = None  # its folder, when it has one


@dataclass
class TwoBlocks:
    """The calibration block, its decoder and the online block (``None`` when calibration
    gave no usable decoder: ``error`` says why)."""

    calibration: BlockRun | None  # None: a session without a calibration block
    report: dict[str, Any] | None
    model: Any | None
    online: BlockRun | None
    calibration_seconds: float
    error: str | None = None

    def summary(self) -> SessionSummary:
        """The run's summary: the online block's, with the calibration section; a run whose
        calibration failed ends ``calibration-failed`` with no online block."""
        block = self.calibration.summary if self.calibration is not None else None
        if self.online is not None:
            summary = replace(self.online.summary)
        else:
            summary = SessionSummary(
                mode=Mode.ONLINE,
                ending="calibration-failed",
                message=self.error,
                irl_converged=False,
            )
        summary.calibration = calibration_summary(block, self.report, self.calibration_seconds)
        if self.error is not None:
            summary.calibration["error"] = self.error
        recording = self.calibration.recording if self.calibration is not None else None
        summary.calibration["recording"] = _text(recording)
        return summary


def _text(path: Any | None) -> str | None:
    return str(path) if path is not None else None


def calibrate_then_online(
    run_block: Callable[[Mode, Any | None], BlockRun],
    calibrate: Callable[[BlockRun], tuple[Any, dict[str, Any]]],
    *,
    tolerate: tuple[type[BaseException], ...] = (),
) -> TwoBlocks:
    """Run a calibration block, calibrate a decoder on it, then the online block with it.

    ``run_block(mode, model)`` runs one block the mode's way (real-time runner or offline);
    ``calibrate(block)`` returns ``(model, report)``. An error of a type in ``tolerate``
    while calibrating (too few clean epochs, a decoder at chance: real outcomes of a short
    block on a weak subject) ends the run without an online block; any other propagates.
    """
    calibration = run_block(Mode.CALIBRATION, None)
    t0 = time.perf_counter()
    report = model = None
    try:
        model, report = calibrate(calibration)
        decoder_belief(model)  # a model the agent cannot read is refused now
    except tolerate as exc:
        seconds = time.perf_counter() - t0
        return TwoBlocks(calibration, report, None, None, seconds, str(exc))
    seconds = time.perf_counter() - t0
    online = run_block(Mode.ONLINE, model)
    return TwoBlocks(calibration, report, model, online, seconds)


def untrained_decoder(config: SessionConfig, eeg: EEGSource) -> Any:
    """The decoder a session without a calibration block starts with: the configured chain
    on the EEG source's EEG channels (by the stream's stated types and the channel-name
    rules), no classifier (:func:`decoder.refit.untrained_model`). Unlike a calibration, no
    channel is judged bad: there are no data yet."""
    from decoder.channels import infer_types
    from decoder.refit import untrained_model

    names = list(eeg.ch_names)
    stated = list(getattr(eeg, "ch_types", None) or ["eeg"] * len(names))  # as the stream says
    eeg_names = [n for n, t in zip(names, infer_types(names, stated), strict=True) if t == "eeg"]
    if not eeg_names:
        raise UserError(f"EEG stream {eeg.name!r} has no EEG channel to decode")
    chain = config.decoder.calibration_settings()
    return untrained_model(eeg_names, eeg.sfreq, chain["filter_settings"], chain["epoch_settings"])


def online_only(run_block: Callable[[Mode, Any | None], BlockRun], model: Any) -> TwoBlocks:
    """A run without a calibration block: the online block with an untrained decoder."""
    return TwoBlocks(None, None, model, run_block(Mode.ONLINE, model), 0.0)


def calibration_summary(
    block: SessionSummary | None, report: dict[str, Any] | None, seconds: float
) -> dict[str, Any]:
    """The ``calibration`` section of a run's summary (the block and the decoder on it;
    ``block`` ``None``: the session had none)."""
    from decoder.preprocessing import FilterSettings, warmup_seconds

    report = report or {}
    epochs = report.get("epoch_settings", {})
    chain = report.get("filter")
    warmup_s = warmup_seconds(FilterSettings.from_dict(chain)) if chain else None
    return {
        "moves": block.moves if block is not None else 0,
        "truth_errors": block.truth_errors if block is not None else 0,
        "cv_auc": report.get("auc"),
        "cv_auc_ci95": report.get("auc_ci95"),
        "cv_balanced_accuracy": report.get("balanced_accuracy"),
        "classifier": report.get("classifier"),
        "calibrated_on": report.get("calibrated_on"),
        # the model's epoch window and the filter's warm-up after a (re)start: what a fault
        # in the online EEG (a NaN sample, a gap) can cost
        "epoch_window_s": [epochs.get("tmin"), epochs.get("tmax")],
        "filter_warmup_s": warmup_s,
        "calibration_seconds": seconds,
    }
