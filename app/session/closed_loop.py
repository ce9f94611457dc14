"""The whole closed loop at CPU speed: ``errp-irl simulate --task closed-loop``.

One run is the demo without LSL and without waiting: the synthetic subject's generator, a
scripted calibration block, calibration of the decoder on the block, then the online session
— the causal decoder and the online IRL — joined by the same
:class:`~app.session.loop.SessionLoop` the live session uses, on a simulated clock
(:func:`~app.session.loop.run_offline`). This measures the whole system, not an oracle:
convergence versus subject SNR and calibration length. The same seed gives the same result to
the bit (every random draw comes from the run's seed; nothing depends on the wall clock).

Runs are independent; :func:`run_sweep` spreads them with joblib (``--jobs``, ``--backend``;
``dask`` runs them on a dask.distributed cluster, see ``docs/session.md``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.errors import AgentInputError
from app import optional_imports
from app.config import SYNTHETIC, SessionConfig
from app.errors import UserError
from app.session.assembly import (
    BlockRun,
    Sources,
    assemble,
    calibrate_then_online,
    calibration_events,
    online_only,
    untrained_decoder,
)
from app.session.calibration import calibrate_raw
from app.session.eeg import SimulatedEEG
from app.session.event_log import EventLog
from app.session.loop import run_offline
from app.session.state import Mode
from app.session.summary import build_summary, write_summary
from decoder.errors import DecoderInputError


def simulate_run(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """:func:`_simulate_run` with one BLAS thread.

    The run's linear algebra is on small matrices, where a second BLAS thread only spins and
    doubles the CPU time a run costs; sweeps run several runs in parallel instead.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return _simulate_run(*args, **kwargs)


def _simulate_run(
    config: SessionConfig,
    *,
    snr: float,
    n_channels: int = SYNTHETIC.channels,
    out: Path | None = None,
    online_eeg: Callable[[SimulatedEEG], Any] | None = None,
    person: Any = None,
) -> dict[str, Any]:
    """One closed-loop run (calibration block, calibration, online session); its summary.

    Parameters
    ----------
    config : SessionConfig
        Task (trajectory, calibration moves, error rate), pacing, IRL settings and the run's
        ``seed`` (the only source of randomness).
    snr : float
        The synthetic subject's ErrP strength.
    n_channels : int
        Synthetic cap size.
    out : Path, optional
        Run folder: ``summary.json`` and the two blocks' ``agent_log.jsonl``.
    online_eeg : callable, optional
        ``online_eeg(subject)`` returns the EEG source the online session's decoder reads
        instead of the subject itself: a wrapper that injects a fault (a NaN sample, a
        dropout) into what the decoder receives, while the subject still watches the moves.
    person : app.synth.recorded.RecordedSubject, optional
        The subject instead of a synthetic one (``snr`` and ``n_channels`` are then unused):
        real recorded epochs, its calibration pool in the calibration block and its online
        pool in the online session.
    """
    from app.synth.person import SimulatedSubject

    wall0, cpu0 = time.perf_counter(), time.process_time()
    rng = np.random.default_rng(config.seed)
    seeds = rng.integers(2**31, size=3)
    recorded = person is not None
    if person is None:
        person = SimulatedSubject(
            np.random.default_rng(seeds[0]),
            n_channels=n_channels,
            trajectory=config.task.trajectory,
            trajectories_file=config.task.trajectories_file,
            snr=snr,
        )
    subject = SimulatedEEG(person)
    sources = Sources(subject, truth=subject, watchers=[subject.see])
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    clock = {"now": 0.0, "next_id": 0}  # the simulated timeline, across both blocks

    base: dict[str, Any] = {}  # the calibration block's epochs, for refits in the session

    def run_block(mode: Mode, model: Any | None) -> BlockRun:
        log = EventLog(out / f"{mode}_log.jsonl" if out is not None else None)
        seed = seeds[1] if mode == Mode.CALIBRATION else seeds[2]
        if recorded:
            person.use_pool("calibration" if mode == Mode.CALIBRATION else "online")
        block = assemble(
            config,
            mode,
            model,
            np.random.default_rng(seed),
            sources,
            log=log,
            decisions_eeg=online_eeg(subject) if online_eeg and model is not None else None,
            first_move_id=clock["next_id"],
            base_epochs=base.get("epochs"),
        )
        clock["now"] = run_offline(block.loop, start=clock["now"])
        clock["next_id"] = block.core.next_move_id
        log.close()
        summary = build_summary(block.core, clock_speed=None)
        summary.score_drift = block.decisions.drift
        raw = None
        if block.capture is not None:
            raw = block.capture.to_raw(calibration_events(block.core))
        return BlockRun(summary, block.core, raw)

    def calibrate(block: BlockRun) -> tuple[Any, dict[str, Any]]:
        model, report = calibrate_raw(block.raw, "simulated block", settings=config.decoder)
        if config.decoder.coadapt:
            base["epochs"] = block_epochs(block.raw, model)
        return model, report

    if config.task.calibration_moves == 0:
        blocks = online_only(run_block, untrained_decoder(config, subject))
    else:
        blocks = calibrate_then_online(
            run_block, calibrate, tolerate=(UserError, DecoderInputError, AgentInputError)
        )
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    summary = blocks.summary()
    summary.trajectory = config.task.trajectory
    summary.seed = config.seed
    summary.describe_subject(person, recorded=recorded, n_channels=n_channels, snr=snr)
    # Timeline of the whole run (calibration block, calibration, online session) per wall
    # second, and per CPU second of this process (what one core does on a shared machine).
    t_done = clock["now"]
    summary.run_timeline_seconds = t_done
    summary.wall_seconds = wall
    summary.cpu_seconds = cpu
    summary.speed_factor = t_done / wall
    summary.speed_factor_cpu = t_done / cpu
    if out is not None:
        write_summary(out / "summary.json", summary)
    return summary.to_dict()


def block_epochs(raw: Any, model: Any) -> tuple[np.ndarray, np.ndarray]:
    """A calibration block's epochs and labels cut with the model's own chain."""
    from app.streams.markers import CORRECT_LABEL, ERROR_LABEL
    from decoder.dataset import extract_epochs

    es = extract_epochs(
        [raw], model.filter, model.epochs, ERROR_LABEL, CORRECT_LABEL, list(model.ch_names)
    )
    return es.X, es.y


def _one(config: SessionConfig, snr: float, n_channels: int, out: str | None) -> dict[str, Any]:
    """One sweep task (module level, so process and cluster backends can pickle it)."""
    optional_imports.install()  # a joblib or dask worker process starts without the CLI's
    return simulate_run(
        config, snr=snr, n_channels=n_channels, out=Path(out) if out is not None else None
    )


def run_sweep(
    config: SessionConfig,
    *,
    snrs: list[float],
    runs: int,
    n_channels: int = SYNTHETIC.channels,
    out: Path | None = None,
    jobs: int = 1,
    backend: str = "loky",
) -> dict[str, Any]:
    """``runs`` closed-loop runs per SNR (seeds ``config.seed + i``); the aggregate summary.

    Run ``i`` of every SNR uses seed ``config.seed + i``, so SNRs are compared on the same
    scripts, agents and backgrounds; the result does not depend on ``jobs`` or ``backend``.
    """
    from joblib import Parallel, delayed, parallel_config

    tasks = [(snr, i) for snr in snrs for i in range(runs)]

    def folder(snr: float, i: int) -> str | None:
        return None if out is None else str(out / f"snr-{snr:g}" / f"run-{i:03d}")

    wall0 = time.perf_counter()
    with parallel_config(backend=backend, n_jobs=jobs):
        results = Parallel()(
            delayed(_one)(replace(config, seed=config.seed + i), snr, n_channels, folder(snr, i))
            for snr, i in tasks
        )
    wall = time.perf_counter() - wall0
    table = []
    for snr in snrs:
        rows = [r for (s, _), r in zip(tasks, results, strict=True) if s == snr]
        table.append(aggregate(snr, rows))
    summary = {
        "task": "closed-loop",
        "trajectory": config.task.trajectory,
        "calibration_moves": config.task.calibration_moves,
        "channels": n_channels,
        "runs_per_snr": runs,
        "seed": config.seed,
        "wall_seconds": wall,
        "by_snr": table,
        "runs": [
            {"snr": s, "run": i, **{k: r.get(k) for k in RUN_KEYS}}
            for (s, i), r in zip(tasks, results, strict=True)
        ],
    }
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_summary(out / "summary.json", summary)
        (out / "summary.md").write_text(markdown_table(summary), encoding="utf-8")
    return summary


#: Per-run figures kept in the aggregate summary.
RUN_KEYS = (
    "irl_converged",
    "ending",
    "moves",
    "online_auc",
    "irl_iterations",
    "undecoded_moves",
    "speed_factor",
    "speed_factor_cpu",
    "irl_stop_reason",
    "irl_belief",
    "online_sensitivity",
    "online_specificity",
)


def aggregate(snr: float, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Converged share (over every run), watched moves (mean, p90, over runs that reached the
    online session), online AUC, calibration CV AUC, runs whose calibration failed."""
    online = [r for r in rows if r["ending"] != "calibration-failed"]
    moves = np.array([r["moves"] for r in online], dtype=float)
    aucs = [r["online_auc"] for r in rows if r["online_auc"] is not None]
    cv = [r["calibration"]["cv_auc"] for r in rows if r["calibration"]["cv_auc"] is not None]
    speed = np.array([r["speed_factor"] for r in rows], dtype=float)
    speed_cpu = np.array([r["speed_factor_cpu"] for r in rows], dtype=float)
    return {
        "snr": snr,
        "runs": len(rows),
        "converged_share": float(np.mean([bool(r["irl_converged"]) for r in rows])),
        "calibration_failed": len(rows) - len(online),
        "watched_moves_mean": float(moves.mean()) if moves.size else None,
        "watched_moves_p90": float(np.percentile(moves, 90)) if moves.size else None,
        "online_auc_mean": float(np.mean(aucs)) if aucs else None,
        "calibration_cv_auc_mean": float(np.mean(cv)) if cv else None,
        "speed_factor_median": float(np.median(speed)),
        "speed_factor_cpu_median": float(np.median(speed_cpu)),
    }


def markdown_table(summary: dict[str, Any]) -> str:
    """The per-SNR table of a sweep, as Markdown."""
    lines = [
        "| SNR | runs | converged | calibration failed | watched moves mean | p90 | online AUC |"
        " calibration CV AUC | speed (wall) | speed (CPU) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in summary["by_snr"]:

        def f(v: float | None, fmt: str = ".3f") -> str:
            return "–" if v is None else format(v, fmt)

        lines.append(
            f"| {row['snr']:g} | {row['runs']} | {row['converged_share']:.0%} | "
            f"{row['calibration_failed']} | "
            f"{f(row['watched_moves_mean'], '.1f')} | {f(row['watched_moves_p90'], '.0f')} | "
            f"{f(row['online_auc_mean'])} | {f(row['calibration_cv_auc_mean'])} | "
            f"{row['speed_factor_median']:.0f}× | {row['speed_factor_cpu_median']:.0f}× |"
        )
    return "\n".join(lines) + "\n"
