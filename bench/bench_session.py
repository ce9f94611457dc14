"""Benchmark: the closed-loop session, live (real-time runner, LSL at the edges) and offline.

Three runs of the same online session (same decoder, same seed, ``--moves`` moves, 64
channels at 512 Hz by default):

1. **live, GUI off** — the demo's path: the in-process synthetic subject, the session's
   outlets (moves, ErrP, agent, the subject's EEG and truth on LSL), the recorder writing
   them, the real-time runner on a clock of ``--speed``;
2. **live, GUI on** — the same with the Qt window (offscreen without a display);
3. **offline** — the same ``SessionLoop`` on a simulated clock (no LSL, no waiting): the peer
   that says what the loop itself costs.

Reported per run: latency from the end of each move's epoch window to its decision reaching
the agent, on the session timeline and in wall-clock ms (median, p99, max); the decoder's own
compute per decision; process CPU (% of one core); and the speed factor (timeline seconds
per wall second and per CPU second). Ratios are against GUI off / offline measured in the
same run (absolute figures on a shared machine are pessimistic).

Run: ``python bench/bench_session.py [--moves 40] [--channels 64] [--speed 1]``
(~``2 × moves × 1.5 / speed`` wall seconds plus a calibration).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import uuid
from dataclasses import replace
from pathlib import Path

import numpy as np
import psutil


def calibrated_model(n_channels: int, seconds: float, permutations: int | None = None):
    """A decoder calibrated on ``seconds`` of a simulated calibration recording
    (``permutations`` label rotations of its significance test, ``None``: the default)."""
    from app.config import DecoderConfig
    from app.session.calibration import calibrate_raw
    from app.synth.signal import simulate_calibration_raw

    raw = simulate_calibration_raw(
        seconds, np.random.default_rng(1), n_channels=n_channels, snr=2.0
    )
    settings = DecoderConfig(permutations=permutations)
    model, report = calibrate_raw(raw, "simulated calibration", settings=settings)
    print(f"decoder: {report['classifier']}, CV AUC {report['auc']:.3f} on {n_channels} channels")
    return model


def _config(prefix: str):
    from app.config import SessionConfig

    config = SessionConfig(seed=0)
    return replace(
        config,
        streams=replace(config.streams, prefix=prefix, eeg=f"{prefix}-synth"),
        irl=replace(config.irl, max_iterations=1000),
    )


def _subject(n_channels: int, t0: float, publisher_name: str | None):
    from app.session.eeg import SimulatedEEG
    from app.synth.person import SimulatedSubject
    from app.synth.subject import SubjectPublisher

    person = SimulatedSubject(np.random.default_rng(5), n_channels=n_channels, t0=t0, snr=2.0)
    publisher = None
    if publisher_name is not None:
        publisher = SubjectPublisher(
            publisher_name, person.ch_names, person.sfreq, f"{publisher_name}-eeg"
        )
    return SimulatedEEG(person, publisher)


def run_live(model, args: argparse.Namespace, gui: bool, out: Path) -> dict:
    from app.session.live import run_session
    from app.session.ports import SessionOutlets
    from app.streams.clock import StreamClock

    prefix = f"bench-session-{uuid.uuid4().hex[:6]}"
    config = _config(prefix)
    clock = StreamClock(args.speed)
    subject = _subject(args.channels, clock.now(), config.streams.eeg)
    drive = None
    if gui:
        from app.gui.qt_loop import drive_in_window

        drive = drive_in_window
    proc = psutil.Process()
    cpu0, wall0 = proc.cpu_times(), time.perf_counter()
    result = run_session(
        config,
        mode="online",
        out=out,
        clock=clock,
        outlets=SessionOutlets.from_config(config.streams),
        subject=subject,
        model=model,
        drive=drive,
        rng=np.random.default_rng(0),
        max_moves=args.moves,
    )
    wall = time.perf_counter() - wall0
    cpu1 = proc.cpu_times()
    cpu = cpu1.user + cpu1.system - cpu0.user - cpu0.system
    return _row(
        "live, GUI on" if gui else "live, GUI off", result.core, result.summary.to_dict(), wall, cpu
    )


def run_offline(model, args: argparse.Namespace) -> dict:
    from app.config import SessionConfig
    from app.session.assembly import make_core, make_decisions
    from app.session.loop import SessionLoop
    from app.session.loop import run_offline as drive
    from app.session.summary import build_summary

    config = SessionConfig(seed=0)
    config = replace(config, irl=replace(config.irl, max_iterations=1000))
    subject = _subject(args.channels, 0.0, None)
    core = make_core(config, "online", model, np.random.default_rng(0), max_moves=args.moves)
    decisions = make_decisions(config, model, subject, None)
    loop = SessionLoop(
        core, eeg=subject, decisions=decisions, truth=subject, watchers=[subject.see]
    )
    proc = psutil.Process()
    cpu0, wall0 = proc.cpu_times(), time.perf_counter()
    drive(loop, start=0.0)
    wall = time.perf_counter() - wall0
    cpu1 = proc.cpu_times()
    cpu = cpu1.user + cpu1.system - cpu0.user - cpu0.system
    summary = build_summary(core, clock_speed=None, wall_seconds=wall)
    summary.decision_compute_ms_p50 = float(np.percentile(decisions.decision_cost_ms, 50))
    return _row("offline (simulated clock)", core, summary.to_dict(), wall, cpu)


def _row(kind: str, core, s: dict, wall: float, cpu: float) -> dict:
    lat = [r.latency_ms for r in core.records() if r.latency_ms is not None]
    speed = s.get("clock_speed")
    return {
        "kind": kind,
        "moves": s["moves"],
        "decoded": s["decoded_moves"],
        "lat_p50": float(np.percentile(lat, 50)),
        "lat_p99": float(np.percentile(lat, 99)),
        "lat_max": float(np.max(lat)),
        "wall_p50": float(np.percentile(lat, 50)) / speed if speed else float("nan"),
        "wall_p99": float(np.percentile(lat, 99)) / speed if speed else float("nan"),
        "compute_p50": s.get("decision_compute_ms_p50") or float("nan"),
        "cpu_pct": cpu / wall * 100,
        "speed_wall": s["timeline_seconds"] / wall,
        "speed_cpu": s["timeline_seconds"] / max(cpu, 1e-9),
        "auc": s["online_auc"] if s["online_auc"] is not None else float("nan"),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=40)
    parser.add_argument("--channels", type=int, default=64)
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument(
        "--calibration-seconds", type=float, default=360.0, help="simulated calibration length"
    )
    parser.add_argument(
        "--permutations",
        type=int,
        default=None,
        help="label rotations of the calibration's significance test (default: the decoder's)",
    )
    parser.add_argument("--no-gui", action="store_true", help="skip the GUI-on run")
    args = parser.parse_args(argv)
    if "DISPLAY" not in os.environ:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    model = calibrated_model(args.channels, args.calibration_seconds, args.permutations)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [run_live(model, args, False, Path(tmp) / "gui-off")]
        if not args.no_gui:
            rows.append(run_live(model, args, True, Path(tmp) / "gui-on"))
    rows.append(run_offline(model, args))
    print(
        f"\n{args.channels} ch @ 512 Hz, {args.moves} moves at 1.5 s, live clock speed "
        f"{args.speed:g}; latency = window end -> decision at the agent (timeline ms and wall "
        "ms); CPU in % of one core; speed = timeline s per wall s / per CPU s"
    )
    print(
        f"{'run':<27}{'moves':>6}{'lat p50':>8}{'p99':>7}{'max':>7}{'wall p50':>9}"
        f"{'p99':>7}{'compute':>8}{'CPU %':>7}{'x wall':>8}{'x CPU':>8}{'AUC':>7}"
    )
    for r in rows:
        print(
            f"{r['kind']:<27}{r['moves']:>6}{r['lat_p50']:>8.1f}{r['lat_p99']:>7.1f}"
            f"{r['lat_max']:>7.1f}{r['wall_p50']:>9.1f}{r['wall_p99']:>7.1f}"
            f"{r['compute_p50']:>8.2f}{r['cpu_pct']:>7.0f}{r['speed_wall']:>8.1f}"
            f"{r['speed_cpu']:>8.1f}{r['auc']:>7.3f}"
        )
    off, offline = rows[0], rows[-1]
    if not args.no_gui:
        on = rows[1]
        print(
            f"GUI on / off: latency p50 x{on['lat_p50'] / off['lat_p50']:.2f}, "
            f"p99 x{on['lat_p99'] / off['lat_p99']:.2f}, CPU x{on['cpu_pct'] / off['cpu_pct']:.2f}"
        )
    print(f"offline / live: timeline per CPU second x{offline['speed_cpu'] / off['speed_cpu']:.1f}")


if __name__ == "__main__":
    main()
