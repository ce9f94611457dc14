"""Benchmark: the full reproduction table (3 trajectories × 6 conditions × 40 runs).

Run by hand (not a test)::

    python bench/bench_simulate.py            # full table, 2 workers, value iteration
    python bench/bench_simulate.py --runs 10  # quicker look

The table uses the value-iteration inner solver: the report's Q-learning needs 10^5–10^6
environment steps per run on the noisy, non-converging conditions (several seconds each in
pure Python), so 720 Q-learning runs cannot fit the 5-minute budget on 2 cores. As a peer
measured in the same process, a subset (trajectory 1, conditions none and 1.0) is also run
with Q-learning, and the per-run time ratio is printed.

Prints the Markdown tables, per-run wall-time median and p99, the total wall time and
whether it is under the 300 s budget.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from agent.errp_models import DecoderSpec
from agent.experiment import ExperimentConfig, condition_label, markdown_table, run_one, summarize
from agent.settings import IRLSettings

#: The six conditions: no ErrP, four symmetric accuracies, one asymmetric decoder that misses
#: errors more often than it raises false alarms (sensitivity 0.7, specificity 0.9), as
#: single-trial ErrP classifiers tuned for few false alarms tend to.
CONDITIONS = (
    None,
    DecoderSpec.from_accuracy(1.0),
    DecoderSpec.from_accuracy(0.9),
    DecoderSpec.from_accuracy(0.8),
    DecoderSpec.from_accuracy(0.7),
    DecoderSpec(sensitivity=0.7, specificity=0.9),
)
BUDGET_S = 300.0


def timed_run(config: ExperimentConfig, cond: DecoderSpec | None, run: int) -> tuple[dict, float]:
    """One run and its wall time in the worker."""
    t0 = time.perf_counter()
    rec = run_one(config, cond, run)
    return rec, time.perf_counter() - t0


def run_table(configs: list[ExperimentConfig], jobs: int) -> tuple[list[dict], list[float], float]:
    """Every (config, condition, run) in one joblib pool; returns summaries, times, wall."""
    tasks = [(cfg, c, r) for cfg in configs for c in cfg.conditions for r in range(cfg.runs)]
    t0 = time.perf_counter()
    out = Parallel(n_jobs=jobs, backend="loky")(delayed(timed_run)(*t) for t in tasks)
    wall = time.perf_counter() - t0
    summaries = []
    times = [dt for _, dt in out]
    k = 0
    for cfg in configs:
        records: dict[str, list[dict]] = {condition_label(c): [] for c in cfg.conditions}
        for c in cfg.conditions:
            for _ in range(cfg.runs):
                records[condition_label(c)].append(out[k][0])
                k += 1
        summaries.append(summarize(cfg, records))
    return summaries, times, wall


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; return 0 when the full table met the budget."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=40)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--peer-runs", type=int, default=10, help="Q-learning peer runs per condition")
    p.add_argument(
        "--max-iterations", type=int, default=1000, help="IRL iterations per run at most"
    )
    p.add_argument("--out", type=Path, default=None, help="write the summaries as JSON here")
    args = p.parse_args(argv)

    configs = [
        ExperimentConfig(
            trajectory=traj,
            conditions=CONDITIONS,
            runs=args.runs,
            seed=args.seed,
            solver="value-iteration",
            irl=IRLSettings(max_iterations=args.max_iterations),
        )
        for traj in (1, 2, 3)
    ]
    print(
        f"# full table: 3 trajectories x {len(CONDITIONS)} conditions x {args.runs} runs, "
        f"value iteration, {args.jobs} workers (cpu_count={os.cpu_count()})",
        flush=True,
    )
    summaries, times, wall = run_table(configs, args.jobs)
    for s in summaries:
        print()
        print(markdown_table(s))
    t = np.asarray(times)
    print(
        f"per-run wall time: median {np.median(t) * 1e3:.1f} ms, p99 "
        f"{np.percentile(t, 99) * 1e3:.1f} ms, max {t.max() * 1e3:.1f} ms, n={t.size}"
    )
    print(
        f"total wall time: {wall:.1f} s (budget {BUDGET_S:.0f} s: "
        f"{'PASS' if wall < BUDGET_S else 'FAIL'})"
    )

    # Peers in the same run: the report's Q-learning on the same (condition, run) tasks,
    # once where both solvers converge fast, once on a noisy condition that never converges.
    peers = []
    for traj, conds, runs in (
        (1, (None, DecoderSpec.from_accuracy(1.0)), args.peer_runs),
        (3, (DecoderSpec.from_accuracy(0.7),), max(2, args.peer_runs // 5)),
    ):
        kw = {
            "trajectory": traj,
            "conditions": conds,
            "runs": runs,
            "seed": args.seed,
            "irl": IRLSettings(max_iterations=args.max_iterations),
        }
        vi = ExperimentConfig(solver="value-iteration", **kw)
        ql = ExperimentConfig(solver="qlearning", **kw)
        _, t_vi, _ = run_table([vi], args.jobs)
        s_ql, t_ql, wall_ql = run_table([ql], args.jobs)
        print()
        print(markdown_table(s_ql[0]))
        names = ", ".join(condition_label(c) for c in conds)
        print(
            f"peer (trajectory {traj}, {names}; {runs} runs each): per-run median "
            f"value-iteration {np.median(t_vi) * 1e3:.1f} ms, qlearning "
            f"{np.median(t_ql) * 1e3:.1f} ms, ratio qlearning/value-iteration "
            f"{np.median(t_ql) / np.median(t_vi):.1f}x (qlearning wall {wall_ql:.1f} s)",
            flush=True,
        )
        peers.append(s_ql[0])
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_summaries.json").write_text(
            json.dumps({"table": summaries, "qlearning_peers": peers, "wall_s": wall}, indent=2)
        )
    return 0 if wall < BUDGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
