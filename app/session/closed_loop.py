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
from app.config import SessionConfig
from app.errors import UserError
from app.session.calibration import calibrate_raw
from app.session.demo import calibration_summary
from app.session.eeg import BlockCapture, SimulatedEEG
from app.session.live import calibration_events, decoder_belief, make_core, make_decisions
from app.session.loop import SessionLoop, run_offline
from app.session.ports import NoDecisions
from app.session.runner import EventLog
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
    n_channels: int = 32,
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
            snr=snr,
        )
    subject = SimulatedEEG(person)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)

    def log_for(name: str) -> EventLog:
        return EventLog(out / f"{name}_log.jsonl" if out is not None else None)

    log = log_for("calibration")
    core = make_core(config, "calibration", None, np.random.default_rng(seeds[1]), log=log)
    capture = BlockCapture(subject.ch_names, subject.sfreq, subject.name)
    loop = SessionLoop(
        core,
        eeg=subject,
        decisions=NoDecisions(),
        truth=subject,
        watchers=[subject.see],
        capture=capture,
    )
    t_end = run_offline(loop, start=0.0)
    log.close()
    block = build_summary(core, clock_speed=None)
    t_cal = time.perf_counter()
    report = None
    try:
        model, report = calibrate_raw(
            capture.to_raw(calibration_events(core)),
            "simulated block",
            permutations=config.decoder.permutations,
        )
        # A decoder whose conservative operating point is no better than chance carries no
        # evidence for the agent (the session refuses it the same way).
        decoder_belief(model)
    except (UserError, DecoderInputError, AgentInputError) as exc:
        # Too few clean epochs of a class, or a decoder at chance: real outcomes of a short
        # block on a weak subject, counted as such.
        summary = _failed_calibration(config, block, str(exc), t_end, wall0, cpu0)
        if report is not None:  # trained, but too weak to use: its figures still count
            summary["calibration"] = calibration_summary(block, report, time.perf_counter() - t_cal)
        summary.update(_subject_summary(person, recorded, n_channels, snr))
        if out is not None:
            write_summary(out / "summary.json", summary)
        return summary
    calibration_seconds = time.perf_counter() - t_cal

    if recorded:
        person.use_pool("online")
    log = log_for("online")
    online = make_core(
        config,
        "online",
        model,
        np.random.default_rng(seeds[2]),
        log=log,
        first_move_id=core.next_move_id,
    )
    eeg = subject if online_eeg is None else online_eeg(subject)
    decisions = make_decisions(config, model, eeg, log)
    loop = SessionLoop(online, eeg=eeg, decisions=decisions, truth=subject, watchers=[subject.see])
    t_done = run_offline(loop, start=t_end)
    log.close()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    summary = build_summary(
        online,
        threshold=online.threshold,
        clock_speed=None,
        wall_seconds=wall,
        extra={"trajectory": config.task.trajectory, "seed": config.seed},
    )
    summary["calibration"] = calibration_summary(block, report, calibration_seconds)
    summary.update(_subject_summary(person, recorded, n_channels, snr))
    # Timeline of the whole run (calibration block, calibration, online session) per wall
    # second, and per CPU second of this process (what one core does on a shared machine).
    summary["run_timeline_seconds"] = t_done
    summary["cpu_seconds"] = cpu
    summary["speed_factor"] = t_done / wall
    summary["speed_factor_cpu"] = t_done / cpu
    if out is not None:
        write_summary(out / "summary.json", summary)
    return summary


def _subject_summary(person, recorded: bool, n_channels: int, snr: float) -> dict[str, Any]:
    """What the subject was: the synthetic one's settings, or the recorded one's pools."""
    if recorded:
        return {
            "recorded_subject": {
                "channels": len(person.ch_names),
                "sfreq": person.sfreq,
                "pools": person.pool_summary(),
            }
        }
    return {"synthetic_subject": {"channels": n_channels, "snr": snr, "sfreq": person.sfreq}}


def _failed_calibration(
    config: SessionConfig, block: dict[str, Any], error: str, t_end: float, wall0, cpu0
) -> dict[str, Any]:
    """The summary of a run whose calibration block could not train a decoder."""
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {
        "mode": "online",
        "ending": "calibration-failed",
        "message": error,
        "moves": 0,
        "online_auc": None,
        "irl_converged": False,
        "irl_iterations": 0,
        "undecoded_moves": 0,
        "trajectory": config.task.trajectory,
        "seed": config.seed,
        "calibration": {
            "moves": block["moves"],
            "truth_errors": block["truth_errors"],
            "cv_auc": None,
            "error": error,
        },
        "run_timeline_seconds": t_end,
        "wall_seconds": wall,
        "cpu_seconds": cpu,
        "speed_factor": t_end / wall,
        "speed_factor_cpu": t_end / cpu,
    }


def _one(config: SessionConfig, snr: float, n_channels: int, out: str | None) -> dict[str, Any]:
    """One sweep task (module level, so process and cluster backends can pickle it)."""
    return simulate_run(
        config, snr=snr, n_channels=n_channels, out=Path(out) if out is not None else None
    )


def run_sweep(
    config: SessionConfig,
    *,
    snrs: list[float],
    runs: int,
    n_channels: int = 32,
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
            {"snr": s, "run": i, **{k: r[k] for k in RUN_KEYS}}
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
