"""Benchmark: cost of the synthetic subject.

1. Generator alone (no LSL): CPU seconds per second of signal in 20 ms chunks, for
   64 ch @ 512 Hz and its peer 32 ch @ 512 Hz, and the resulting headroom (how many times
   faster than real time one core could go).
2. The whole :class:`SyntheticSubject` (generator + LSL outlet + pacing thread) streaming
   64 ch @ 512 Hz in real time for ``--seconds``, and 32 ch at clock speed 10 (the demo's
   accelerated timeline): process CPU as % of one core, samples pushed vs expected.

Run: ``python bench/bench_synth.py [--seconds 10] [--signal-seconds 60]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import psutil


def generator_cost(n_channels: int, seconds: float = 60.0, chunk_s: float = 0.02) -> dict:
    from app.synth.signal import EEGGenerator

    gen = EEGGenerator(np.random.default_rng(0), n_channels=n_channels, sfreq=512.0)
    chunk = round(512 * chunk_s)
    n_chunks = int(seconds / chunk_s)
    per_chunk = []
    for k in range(n_chunks):
        if k % 90 == 0:  # a move every ~1.8 s, a fifth of them errors
            gen.add_event(gen.time + 0.01, k % 450 == 0)
        t = time.process_time()
        gen.generate(chunk)
        per_chunk.append(time.process_time() - t)
    total = float(np.sum(per_chunk))
    return {
        "channels": n_channels,
        "cpu_per_signal_s": total / seconds,
        "chunk_p50_us": float(np.median(per_chunk) * 1e6),
        "chunk_p99_us": float(np.percentile(per_chunk, 99) * 1e6),
        "x_realtime": seconds / total,
    }


def subject_cost(n_channels: int, speed: float, seconds: float) -> dict:
    from app.streams.clock import StreamClock
    from app.synth.subject import SyntheticSubject

    proc = psutil.Process()
    subject = SyntheticSubject(
        np.random.default_rng(0),
        name=f"bench-synth-{n_channels}-{speed:g}",
        n_channels=n_channels,
        open_loop=True,
        clock=StreamClock(speed),
        duration=seconds * speed,
    )
    c0, t0 = proc.cpu_times(), time.perf_counter()
    subject.start()
    subject.join()
    c1, t1 = proc.cpu_times(), time.perf_counter()
    subject.stop()
    cpu = (c1.user + c1.system - c0.user - c0.system) / (t1 - t0) * 100
    return {
        "channels": n_channels,
        "speed": speed,
        "wall_s": t1 - t0,
        "cpu_pct": cpu,
        "pushed": subject.n_pushed,
        "expected": int(seconds * speed * 512) + 1,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="wall seconds per LSL run")
    p.add_argument("--signal-seconds", type=float, default=60.0, help="generator-alone signal")
    args = p.parse_args(argv)
    print(f"generator alone, 20 ms chunks, {args.signal_seconds:g} s of signal")
    print(f"{'ch':>4}{'CPU s/s':>10}{'chunk p50 µs':>14}{'chunk p99 µs':>14}{'x real time':>13}")
    rows = [generator_cost(64, args.signal_seconds), generator_cost(32, args.signal_seconds)]
    for r in rows:
        print(
            f"{r['channels']:>4}{r['cpu_per_signal_s']:>10.4f}{r['chunk_p50_us']:>14.0f}"
            f"{r['chunk_p99_us']:>14.0f}{r['x_realtime']:>13.1f}"
        )
    print(
        f"64 ch / 32 ch cost ratio: {rows[0]['cpu_per_signal_s'] / rows[1]['cpu_per_signal_s']:.2f}"
    )
    print(f"\nSyntheticSubject on LSL, {args.seconds:g} s wall each")
    print(f"{'ch':>4}{'speed':>7}{'CPU % core':>12}{'pushed':>9}{'expected':>10}")
    for ch, speed in ((64, 1.0), (32, 1.0), (32, 10.0)):
        r = subject_cost(ch, speed, args.seconds)
        print(f"{ch:>4}{speed:>7g}{r['cpu_pct']:>12.1f}{r['pushed']:>9}{r['expected']:>10}")


if __name__ == "__main__":
    main()
