"""Benchmark: every world × IRL method × ErrP condition, the table of ``docs/agent.md``.

Worlds: the report's 10 × 10 grid with trajectories 1, 3 and 3x, ``maze50``, ``open200`` and
``reach``. Methods: ``projection-tabular`` (projection + value iteration),
``projection-approx`` (projection + the linear fitted value iteration on RBFs, or
``--approx-solver``), ``maxent-linear`` and ``non-linear`` (deep MaxEnt, MLP reward).
ErrP conditions: none, 1.0, 0.8, 0.7 (simulated decoders); with a decoder, every method
keeps the evidence memory (posterior per pair) as its ErrP feature (``simulate --task
online``'s feature).

Per cell it runs ``--runs`` runs (one process, one after the other) through
:func:`agent.world_runs.run_world_one` and reports runs that do the task (the
demonstration; its loop cut out for 3x; for the reach, correct moves to the target), mean
IRL iterations and watched moves, mean CPU seconds per run (this process's own time, i.e.
what one core would need; runs.jsonl also has the wall time, larger on a shared machine)
and the mean share of the target path the final rollout follows (*prefix*). With a decoder,
the projection methods run the online learner (:class:`agent.online.OnlineIRL`; its own
stop rules, so pass ``--max-iterations 1000``, its default, for its cells). Every run is
appended to ``--out``/runs.jsonl as it finishes, so an interrupted
bench keeps what it measured; ``--table-only`` rebuilds the table from that file, and
``--first-run K`` adds runs K, K + 1, … to cells already there.

Run: ``OPENBLAS_NUM_THREADS=1 python bench/bench_worlds_table.py --runs 3 --out runs/table``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

#: (label, world, trajectory, max IRL iterations, feature set or None for the world's) of
#: the table's rows. The maze uses the tabular basis: RBFs over (x, y) blur corridors one
#: wall apart, and a reward over them cannot tell the corridors' directions apart.
WORLDS = (
    ("report T1", "report", 1, 200, None),
    ("report T3", "report", 3, 200, None),
    ("report 3x", "report", "3x", 200, None),
    ("reach", "reach", 1, 100, None),
    ("maze50", "maze50", 1, 300, "tabular"),
    ("open200", "open200", 1, 100, None),
)
METHODS = ("projection-tabular", "projection-approx", "maxent-linear", "non-linear")
CONDITIONS = ("none", "1.0", "0.8", "0.7")


def _config(world: str, trajectory, method: str, max_iterations: int, approx: str, seed: int,
            features: str | None = None):
    from agent.experiment import ExperimentConfig
    from agent.settings import IRLSettings
    from agent.world_runs import cached_world

    algorithm, solver = {
        "projection-tabular": ("projection", "value-iteration"),
        "projection-approx": ("projection", approx),
        "maxent-linear": ("maxent", "value-iteration"),
        "non-linear": ("deep-maxent", "value-iteration"),
    }[method]
    maxent = algorithm in ("maxent", "deep-maxent")
    return ExperimentConfig(
        task="online",
        world=world,
        trajectory=trajectory,
        method=algorithm if maxent else None,
        solver=solver,
        errp_feature="evidence",
        irl=IRLSettings(
            algorithm="projection",
            gamma=cached_world(world).gamma,
            max_iterations=max_iterations,
            watched_budget=100000,
        ),
        seed=seed,
        features=features,
    )


def table(rows: list[dict], runs_note: str) -> str:
    """Markdown table of the recorded runs (the columns of ``docs/agent.md``'s table).

    *prefix* is the mean share of the target path the final rollout follows before it first
    leaves it; *CPU s* this process's CPU time per run.
    """
    cells: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        cells[(r["row"], r["method"], r["errp"])].append(r)
    lines = [
        "| world | method | ErrP | runs | task done | iterations | watched moves | CPU s | prefix |"
        f"  ({runs_note})",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, *_ in WORLDS:
        for method in METHODS:
            for cond in CONDITIONS:
                rs = cells.get((label, method, cond))
                if not rs:
                    continue
                n = len(rs)

                def mean(key, rs=rs):
                    return sum(r[key] for r in rs) / len(rs)

                lines.append(
                    f"| {label} | {method} | {cond} | {n} | {sum(r['done'] for r in rs)}/{n} | "
                    f"{mean('iterations'):.0f} | {mean('watched_moves'):.0f} | "
                    f"{mean('cpu_s'):.1f} | {mean('demo_prefix'):.2f} |"
                )
    return "\n".join(lines).replace("|  (", "| (") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--first-run", type=int, default=0,
                        help="index of the first run (extend a cell already in --out: "
                             "--first-run 5 --runs 15 adds runs 5-19)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worlds", nargs="+", default=[w[0] for w in WORLDS],
                        help="row labels to run, e.g. 'report T3' maze50")
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--errp", nargs="+", default=list(CONDITIONS))
    parser.add_argument("--approx-solver", default="fitted-q",
                        choices=("fitted-q", "lspi", "mlp-q"))
    parser.add_argument("--max-iterations", type=int, default=None,
                        help="override every world's iteration cap")
    parser.add_argument("--out", default="runs/worlds-table")
    parser.add_argument("--table-only", action="store_true",
                        help="only rebuild the table from --out/runs.jsonl")
    args = parser.parse_args(argv)

    from agent.errp_models import parse_decoder
    from agent.world_runs import run_world_one

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "runs.jsonl"
    if not args.table_only:
        for label, world, trajectory, cap, features in WORLDS:
            if label not in args.worlds:
                continue
            for method in args.methods:
                config = _config(world, trajectory, method, args.max_iterations or cap,
                                 args.approx_solver, args.seed, features)
                for cond_text in args.errp:
                    cond = parse_decoder(cond_text)
                    for run in range(args.first_run, args.first_run + args.runs):
                        t0, c0 = time.perf_counter(), time.process_time()
                        rec = run_world_one(config, cond, run)
                        row = {
                            "row": label,
                            "method": method,
                            "errp": cond_text,
                            "run": run,
                            "done": bool(rec["follows_reachable"]),
                            "converged": bool(rec["converged"]),
                            "iterations": rec["iterations"],
                            "watched_moves": rec["watched_moves"],
                            "demo_prefix": rec["demo_prefix"],
                            "wall_s": time.perf_counter() - t0,
                            "cpu_s": time.process_time() - c0,
                        }
                        with log.open("a", encoding="utf-8") as f:
                            f.write(json.dumps(row) + "\n")
                        print(json.dumps(row), flush=True)
    rows = [json.loads(line) for line in log.read_text(encoding="utf-8").splitlines() if line]
    counts = sorted({n for n in _cell_counts(rows)})
    text = table(rows, f"runs per cell: {', '.join(map(str, counts))}")
    (out / "table.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


def _cell_counts(rows: list[dict]) -> list[int]:
    cells: dict[tuple, int] = defaultdict(int)
    for r in rows:
        cells[(r["row"], r["method"], r["errp"])] += 1
    return list(cells.values())


if __name__ == "__main__":
    raise SystemExit(main())
