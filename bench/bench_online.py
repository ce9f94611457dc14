"""Benchmark: the online learner's whole table (what a person would have to watch).

Run by hand (not a test)::

    python bench/bench_online.py               # 40 runs per cell, 2 workers
    python bench/bench_online.py --runs 10     # quicker look

Cells: trajectories 1, 2, 3 and the self-crossing ``3x``; decoders 100/90/80/70 %,
sensitivity/specificity 0.9/0.7 and 0.7/0.9, and a 70 % decoder the agent is told is 80 %;
plus suboptimal demonstrations (20 % of the moves replaced by detours) with an 80 % decoder.
As a peer measured in the same run, the majority-vote learner (30-move rollouts) and this
learner on T3 at 70 %, per-run median time and ratio.
Prints one Markdown table per trajectory, the per-run wall time (median, p99), the total
wall time against the 300 s budget, and whether every cell met the bars
(≥ 39/40 succeeded; T3 at 70 %: mean watched moves < 800, p90 < 1,200; detours: ≥ 36/40).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from agent.decoder_belief import DecoderBelief
from agent.errp_models import DecoderSpec
from agent.experiment import ExperimentConfig, condition_label, markdown_table, run_one, summarize
from agent.settings import IRLSettings

TRAJECTORIES = (1, 2, 3, "3x")
DECODERS = (
    DecoderSpec.from_accuracy(1.0),
    DecoderSpec.from_accuracy(0.9),
    DecoderSpec.from_accuracy(0.8),
    DecoderSpec.from_accuracy(0.7),
    DecoderSpec(sensitivity=0.9, specificity=0.7),
    DecoderSpec(sensitivity=0.7, specificity=0.9),
)
BUDGET_S = 300.0


def experiments(
    runs: int, seed: int, trajectories=TRAJECTORIES
) -> list[tuple[str, ExperimentConfig]]:
    """Every (name, config) of the table."""
    out = []
    for traj in trajectories:
        base = ExperimentConfig(
            task="online",
            trajectory=traj,
            conditions=DECODERS,
            runs=runs,
            seed=seed,
            errp_feature="evidence",
        )
        out.append((f"{traj}", base))
        misjudged = (DecoderSpec.from_accuracy(0.7),)
        believed = DecoderBelief.symmetric(0.8)
        out.append((f"{traj} told 0.8", replace(base, conditions=misjudged, belief=believed)))
        detours = (DecoderSpec.from_accuracy(0.8),)
        out.append((f"{traj} detours", replace(base, conditions=detours, demo_corruption=0.2)))
    return out


def timed_run(config: ExperimentConfig, cond: DecoderSpec, run: int) -> tuple[dict, float]:
    """One run and its wall time in the worker."""
    t0 = time.perf_counter()
    rec = run_one(config, cond, run)
    return rec, time.perf_counter() - t0


def check(name: str, summary: dict) -> list[str]:
    """The bars (see the module docstring) that a summary misses (empty when all are met)."""
    misses = []
    for c in summary["conditions"]:
        n = c["runs"]
        need = int(np.ceil(0.9 * n)) if "detours" in name else n - max(1, n // 40)
        label = f"{name} / {c['label']}"
        if c["succeeded"] < need:
            misses.append(f"{label}: {c['succeeded']}/{n} succeeded (need {need})")
        if name == "3" and c["label"] == "0.7":
            if (c["watched_moves_success_mean"] or np.inf) >= 800:
                misses.append(f"{label}: mean watched {c['watched_moves_success_mean']}")
            if c["watched_moves_p90"] >= 1200:
                misses.append(f"{label}: p90 watched {c['watched_moves_p90']}")
    return misses


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; return 0 when the table met the time budget."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=40)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--trajectory",
        action="append",
        type=lambda t: int(t) if t.isdigit() else t,
        help="only these trajectories (repeatable; default 1, 2, 3, 3x)",
    )
    p.add_argument("--out", type=Path, default=None, help="write the summaries as JSON here")
    args = p.parse_args(argv)

    exps = experiments(args.runs, args.seed, tuple(args.trajectory or TRAJECTORIES))
    tasks = [(cfg, c, r) for _, cfg in exps for c in cfg.conditions for r in range(cfg.runs)]
    print(
        f"# online table: {len(exps)} experiments, {len(tasks)} runs, "
        f"{args.jobs} workers (cpu_count={os.cpu_count()})",
        flush=True,
    )
    t0 = time.perf_counter()
    out = Parallel(n_jobs=args.jobs, backend="loky")(
        delayed(timed_run)(cfg, c, r) for cfg, c, r in tasks
    )
    wall = time.perf_counter() - t0
    summaries = {}
    k = 0
    misses: list[str] = []
    for name, cfg in exps:
        records: dict[str, list[dict]] = {condition_label(c): [] for c in cfg.conditions}
        for c in cfg.conditions:
            for _ in range(cfg.runs):
                records[condition_label(c)].append(out[k][0])
                k += 1
        summaries[name] = summarize(cfg, records)
        print()
        print(markdown_table(summaries[name]))
        misses += check(name, summaries[name])
    times = np.asarray([dt for _, dt in out])

    # Peer in the same run: the majority-vote learner (30-move rollouts) on T3 at 70 %.
    peer_cfg = ExperimentConfig(
        task="online",
        trajectory=3,
        conditions=(DecoderSpec.from_accuracy(0.7),),
        runs=max(2, args.runs // 4),
        seed=args.seed,
        errp_feature="vote",
        irl=IRLSettings(max_rollout_moves=30),
    )
    peer_new = replace(peer_cfg, errp_feature="evidence", irl=IRLSettings())
    lines = []
    medians = {}
    for label, cfg in (("vote loop (main)", peer_cfg), ("evidence learner", peer_new)):
        res = Parallel(n_jobs=args.jobs, backend="loky")(
            delayed(timed_run)(cfg, cfg.conditions[0], r) for r in range(cfg.runs)
        )
        recs = [rec for rec, _ in res]
        ok = sum(bool(r["converged"] and r["reproduces_demo"]) for r in recs)
        medians[label] = float(np.median([dt for _, dt in res]))
        watched = np.percentile([r["watched_moves"] for r in recs], 90)
        lines.append(
            f"peer T3 70 % {label}: {ok}/{cfg.runs} succeeded, per-run median "
            f"{medians[label] * 1e3:.1f} ms, watched p90 {watched:.0f}"
        )
    ratio = medians["vote loop (main)"] / medians["evidence learner"]
    print("\n".join(lines) + f"\nper-run time ratio vote/evidence: {ratio:.2f}x")
    print(
        f"per-run wall time: median {np.median(times) * 1e3:.1f} ms, p99 "
        f"{np.percentile(times, 99) * 1e3:.1f} ms, max {times.max() * 1e3:.1f} ms, "
        f"n={times.size}"
    )
    print("bars: " + ("all met" if not misses else "MISSED — " + "; ".join(misses)))
    print(
        f"total wall time: {wall:.1f} s (budget {BUDGET_S:.0f} s: "
        f"{'PASS' if wall < BUDGET_S else 'FAIL'})"
    )
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_online.json").write_text(
            json.dumps({"summaries": summaries, "wall_s": wall, "misses": misses}, indent=2)
        )
    return 0 if wall < BUDGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
