"""Benchmark: ``simulate --task closed-loop`` at default settings, per CPU second.

Runs the whole closed loop (calibration block, calibration with its significance test,
online session) for ``--runs`` seeds in this process, after one warm-up run that pays the
imports, and prints each run's timeline seconds per CPU second of this process; the same
seeds with ``--permutations 0`` (no significance test) are the peer in the same run.

Run: ``python bench/bench_closed_loop.py [--runs 3]``
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np


def one(seed: int, permutations: int | None) -> tuple[float, dict]:
    """Timeline seconds per CPU second of one run, and its summary."""
    from app.config import SessionConfig
    from app.session.closed_loop import simulate_run

    config = replace(SessionConfig(), seed=seed)
    if permutations is not None:
        config = replace(config, decoder=replace(config.decoder, permutations=permutations))
    cpu = time.process_time()
    summary = simulate_run(config, snr=1.0)
    cpu = time.process_time() - cpu
    return summary["run_timeline_seconds"] / cpu, summary


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args(argv)
    one(1000, 0)  # warm-up: imports and first-call costs
    for label, perms in (("default", None), ("--permutations 0", 0)):
        speeds = []
        for seed in range(args.runs):
            x, s = one(seed, perms)
            speeds.append(x)
            print(f"{label:>18} seed {seed}: {x:7.1f} x real time per CPU second "
                  f"({s['ending']}, {s['moves']} online moves)", flush=True)  # fmt: skip
        print(f"{label:>18} median: {np.median(speeds):7.1f} x", flush=True)


if __name__ == "__main__":
    main()
