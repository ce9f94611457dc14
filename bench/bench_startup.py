"""Benchmark: what a command that touches a model pays to import the decoder's libraries.

Each repetition starts fresh interpreters, alternating, that import what ``calibrate``,
``evaluate`` and an online ``session`` import before their first real step (pyRiemann and
skops on top of the decoder), with and without :func:`app.optional_imports.install` (which
the command line runs first). The peer is a bare ``python -c pass``. Reported: median CPU
seconds (user + system of the child) and wall seconds of each, and whether PyTorch and Dask
were loaded.

Run: ``python bench/bench_startup.py [--repeats 5]`` (one interpreter at a time).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

TREE = Path(__file__).resolve().parents[1]
IMPORTS = "import decoder.calibration, decoder.persistence, pyriemann, skops.io"
REPORT = "import json, sys; print(json.dumps({m: m in sys.modules for m in ('torch', 'dask')}))"
PROBES = {
    "bare interpreter (peer)": "pass",
    "decoder imports, as before": f"{IMPORTS}; {REPORT}",
    "decoder imports, optional_imports.install()": (
        f"from app import optional_imports; optional_imports.install(); {IMPORTS}; {REPORT}"
    ),
}


def _child(code: str) -> tuple[float, float, str]:
    env = {**os.environ, "PYTHONPATH": str(TREE), "OPENBLAS_NUM_THREADS": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, done.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    rows: dict[str, list[tuple[float, float, str]]] = {name: [] for name in PROBES}
    for _ in range(args.repeats):
        for name, code in PROBES.items():  # alternating: the machine's load hits all alike
            rows[name].append(_child(code))
    print(f"load average {os.getloadavg()[0]:.1f}; {args.repeats} repeats; medians")
    print("| imports | CPU s | wall s | loaded |")
    print("|---|---|---|---|")
    medians = {}
    for name, runs in rows.items():
        cpu = statistics.median(r[0] for r in runs)
        wall = statistics.median(r[1] for r in runs)
        loaded = json.loads(runs[-1][2]) if runs[-1][2] else {}
        medians[name] = cpu
        said = ", ".join(m for m, yes in loaded.items() if yes) or "-"
        print(f"| {name} | {cpu:.2f} | {wall:.2f} | {said} |")
    plain, lean = (medians[n] for n in list(PROBES)[1:])
    print(f"\nratio (install / before): {lean / plain:.2f} of the CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
