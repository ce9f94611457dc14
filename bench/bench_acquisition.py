"""Benchmark: LSL acquisition of a wide, fast stream (64 ch @ 2048 Hz by default).

A pusher subprocess streams ``channels`` EEG channels plus a sample counter at ``srate``
in chunks of ``chunk`` samples, each stamped with ``local_clock()`` at push time. This
process receives it three ways, one after the other, on the same pusher settings:

* ``StreamReceiver`` (dejitter on, the default) — the product;
* ``StreamReceiver(dejitter=False)``;
* a bare pylsl ``pull_chunk`` loop (the peer: what LSL itself costs).

It reports whether every sample arrived (counter channel), the latency from push to
availability (median, p99), and the CPU this process used (% of one core).

Run: ``python bench/bench_acquisition.py [--seconds 20] [--channels 64] [--srate 2048]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import uuid

import numpy as np
import psutil
import pylsl


def push(args: argparse.Namespace) -> None:
    from app.streams.info import stream_info

    names = [f"ch{i}" for i in range(args.channels)] + ["idx"]
    outlet = pylsl.StreamOutlet(stream_info("bench", "EEG", names, args.srate, args.source_id))
    while not outlet.have_consumers():
        time.sleep(0.01)
    rng = np.random.default_rng(0)
    block = rng.standard_normal((args.chunk, args.channels + 1)).astype(np.float32) * 10
    n = 0
    t0 = time.perf_counter()
    end = t0 + args.seconds + 2
    while time.perf_counter() < end:
        due = t0 + (n + args.chunk) / args.srate
        time.sleep(max(0.0, due - time.perf_counter()))
        block[:, -1] = np.arange(n, n + args.chunk)
        outlet.push_chunk(block, pylsl.local_clock())
        n += args.chunk


def measure(kind: str, args: argparse.Namespace) -> dict:
    from app.streams.receivers import StreamReceiver

    sid = f"bench-{uuid.uuid4().hex[:8]}"
    pusher = subprocess.Popen(
        [sys.executable, __file__, "--role", "push", "--source-id", sid,
         "--channels", str(args.channels), "--srate", str(args.srate),
         "--chunk", str(args.chunk), "--seconds", str(args.seconds)],
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    proc = psutil.Process()
    lat: list[float] = []
    try:
        if kind == "bare":
            info = pylsl.resolve_byprop("source_id", sid, timeout=30)[0]
            inlet = pylsl.StreamInlet(info, processing_flags=pylsl.proc_clocksync)
            inlet.open_stream(timeout=5)
            idx_all = []
            c0, t0 = proc.cpu_times(), time.perf_counter()
            while time.perf_counter() - t0 < args.seconds:
                data, ts = inlet.pull_chunk(
                    timeout=0.05, max_samples=1024, min_samples=1, as_numpy=True
                )
                if len(ts):
                    lat.append(pylsl.local_clock() - ts[-1])
                    idx_all.append(data[:, -1].copy())
            c1, t1 = proc.cpu_times(), time.perf_counter()
            idx = np.concatenate(idx_all)
            gaps = int(np.sum(np.diff(idx) != 1))
        else:
            rx = StreamReceiver(
                source_id=sid,
                index_channel="idx",
                bufsize=args.seconds + 5,
                dejitter=(kind == "receiver"),
                timeout=30,  # the pusher is a fresh interpreter: slow to start on a busy host
            ).connect()
            c0, t0 = proc.cpu_times(), time.perf_counter()
            time.sleep(args.seconds)
            c1, t1 = proc.cpu_times(), time.perf_counter()
            rx.check()
            data, _ = rx.get_data()
            idx = data[-1]
            gaps = len(rx.gaps)
            lat = list(rx._latency[: min(rx._n_latency, len(rx._latency))])
            rx.disconnect()
    finally:
        # The pusher runs 2 s past the window as a margin; once measured, it has done its job.
        pusher.terminate()
        pusher.wait(timeout=30)
    cpu = (c1.user + c1.system - c0.user - c0.system) / (t1 - t0) * 100
    n = len(idx)
    contiguous = bool(np.all(np.diff(idx) == 1))
    return {
        "kind": kind,
        "samples": n,
        "expected": int((t1 - t0) * args.srate),
        "contiguous": contiguous,
        "gaps": gaps,
        "lat_p50_ms": float(np.median(lat) * 1e3) if lat else float("nan"),
        "lat_p99_ms": float(np.percentile(lat, 99) * 1e3) if lat else float("nan"),
        "cpu_pct": cpu,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--role", default="main", choices=["main", "push"])
    p.add_argument("--source-id", default="")
    p.add_argument("--channels", type=int, default=64)
    p.add_argument("--srate", type=float, default=2048.0)
    p.add_argument("--chunk", type=int, default=32)
    p.add_argument("--seconds", type=float, default=20.0)
    args = p.parse_args(argv)
    if args.role == "push":
        push(args)
        return
    print(
        f"{args.channels} ch + counter @ {args.srate:g} Hz, chunks of {args.chunk} "
        f"({args.chunk / args.srate * 1e3:.1f} ms), {args.seconds:g} s each"
    )
    rows = [measure(k, args) for k in ("receiver", "receiver-nodejitter", "bare")]
    print(
        f"{'variant':<22}{'samples':>9}{'contig':>8}{'gaps':>6}"
        f"{'p50 ms':>9}{'p99 ms':>9}{'CPU %':>8}"
    )
    for r in rows:
        print(
            f"{r['kind']:<22}{r['samples']:>9}{r['contiguous']!s:>8}{r['gaps']:>6}"
            f"{r['lat_p50_ms']:>9.2f}{r['lat_p99_ms']:>9.2f}{r['cpu_pct']:>8.1f}"
        )
    bare = rows[-1]
    for r in rows[:-1]:
        print(
            f"{r['kind']} / bare pylsl: CPU x{r['cpu_pct'] / max(bare['cpu_pct'], 1e-9):.2f}, "
            f"p50 latency x{r['lat_p50_ms'] / max(bare['lat_p50_ms'], 1e-9):.2f}"
        )


if __name__ == "__main__":
    main()
