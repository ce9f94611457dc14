"""Benchmark: a full closed-loop session at real-time pacing, 64 channels at 512 Hz, GUI on/off.

One process holds the synthetic subject (closed loop on LSL), the acquisition thread, the
recorder, the decoder, the session runner and — in the second run — the Qt window (offscreen
when there is no display). Both runs use the same decoder, calibrated first on a simulated
64-channel calibration recording, and the same seed.

Reported per run: latency from the end of each move's epoch window to its decision reaching
the agent (median, p99, max; real time, so timeline = wall), the decoder's own compute per
decision (the peer: what decoding costs without the transport), and CPU (% of one core) of the
whole process and of the session's threads without the synthetic subject (which stands in
for an amplifier). The GUI-on run is compared to the GUI-off one (ratio).

Run: ``python bench/bench_session.py [--moves 40] [--channels 64] [--speed 1]``
(~``2 × (moves × 1.5 + 10)`` seconds at speed 1).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
import uuid
from dataclasses import replace
from pathlib import Path

import numpy as np
import psutil


def _thread_cpu() -> dict[int, float]:
    return {t.id: t.user_time + t.system_time for t in psutil.Process().threads()}


def calibrated_model(n_channels: int, out: Path):
    """A decoder calibrated on 6 simulated minutes of the subject's montage."""
    from app.synth.signal import simulate_calibration_raw
    from decoder.calibration import calibrate

    raw = simulate_calibration_raw(360.0, np.random.default_rng(1), n_channels=n_channels, snr=2.0)
    model, report = calibrate([raw], "error", "correct")
    print(f"decoder: {report['classifier']}, CV AUC {report['auc']:.3f} on {n_channels} channels")
    return model


def run_once(model, args, gui: bool, out: Path) -> dict:
    from agent.gridworld import GridWorld
    from app.config import SessionConfig
    from app.session.demo import prompt_subject_class
    from app.session.live import SessionStreams, run_session
    from app.streams.clock import StreamClock

    prefix = f"bench-session-{uuid.uuid4().hex[:6]}"
    clock = StreamClock(args.speed)
    config = SessionConfig(seed=0, gui=gui)
    config = replace(
        config,
        streams=replace(config.streams, prefix=prefix, eeg=f"{prefix}-synth"),
        irl=replace(config.irl, max_iterations=1000),
    )
    before = {t.native_id for t in threading.enumerate()}
    subject = prompt_subject_class()(
        np.random.default_rng(5),
        name=config.streams.eeg,
        n_channels=args.channels,
        clock=clock,
        moves_stream=config.streams.moves(),
        chunk_seconds=min(0.02, 0.008 / args.speed),
        source_id=f"{prefix}-eeg",
        snr=2.0,
    ).start()
    subject_threads = {t.native_id for t in threading.enumerate()} - before
    streams = SessionStreams(config, clock, GridWorld())
    proc = psutil.Process()
    cpu0, threads0, wall0 = proc.cpu_times(), _thread_cpu(), time.perf_counter()
    try:
        result = run_session(
            config,
            mode="online",
            out=out,
            clock=clock,
            streams=streams,
            model=model,
            truth_stream=subject.truth_name,
            gui=gui,
            rng=np.random.default_rng(0),
            max_moves=args.moves,
        )
    finally:
        wall = time.perf_counter() - wall0
        cpu1, threads1 = proc.cpu_times(), _thread_cpu()
        subject.stop()
    total = (cpu1.user + cpu1.system - cpu0.user - cpu0.system) / wall * 100
    subj = sum(threads1.get(t, 0) - threads0.get(t, 0) for t in subject_threads) / wall * 100
    lat = [r.latency_ms for r in result.core.records() if r.latency_ms is not None]
    s = result.summary
    return {
        "gui": gui,
        "moves": s["moves"],
        "decoded": s["decoded_moves"],
        "undecoded": s["undecoded_moves"],
        "latency_p50": float(np.percentile(lat, 50)),
        "latency_p99": float(np.percentile(lat, 99)),
        "latency_max": float(np.max(lat)),
        "compute_p50": s.get("decision_compute_ms_p50"),
        "cpu_total": total,
        "cpu_subject": subj,
        "cpu_session": total - subj,
        "auc": s["online_auc"],
        "wall": wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=40)
    parser.add_argument("--channels", type=int, default=64)
    parser.add_argument("--speed", type=float, default=1.0)
    args = parser.parse_args()
    if "DISPLAY" not in os.environ:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    with tempfile.TemporaryDirectory() as tmp:
        model = calibrated_model(args.channels, Path(tmp))
        rows = [run_once(model, args, gui, Path(tmp) / f"gui-{gui}") for gui in (False, True)]
    print(
        f"\n{args.channels} ch @ 512 Hz, {args.moves} moves at 1.5 s, clock speed {args.speed:g} "
        f"(latency in ms of session timeline; CPU in % of one core)"
    )
    head = (
        "gui  moves decoded  lat p50  lat p99  lat max  compute p50  "
        "CPU total  CPU session  CPU synth  AUC"
    )
    print(head)
    for r in rows:
        print(
            f"{'on ' if r['gui'] else 'off'}  {r['moves']:5d} {r['decoded']:7d} "
            f"{r['latency_p50']:8.1f} {r['latency_p99']:8.1f} {r['latency_max']:8.1f} "
            f"{r['compute_p50'] or float('nan'):12.2f} {r['cpu_total']:10.1f} "
            f"{r['cpu_session']:12.1f} {r['cpu_subject']:10.1f} {r['auc'] or float('nan'):5.3f}"
        )
    off, on = rows
    print(
        f"GUI on / off: latency p50 x{on['latency_p50'] / off['latency_p50']:.2f}, "
        f"p99 x{on['latency_p99'] / off['latency_p99']:.2f}, "
        f"session CPU x{on['cpu_session'] / max(off['cpu_session'], 1e-9):.2f}; "
        f"end-to-end p50 / decoder compute p50: x"
        f"{off['latency_p50'] / max(off['compute_p50'] or 1e-9, 1e-9):.1f}"
    )


if __name__ == "__main__":
    main()
