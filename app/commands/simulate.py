"""``errp-irl simulate``: reproduce the seed report's IRL (and plain-RL) experiments.

Runs are independent and parallelised with joblib (``--jobs``, ``--backend``); results go
to ``OUT/summary.json``, ``OUT/summary.md``, ``OUT/runs.json`` and ``OUT/convergence.png``.
"""

from __future__ import annotations

import argparse

HELP = "Reproduce the report's IRL/RL experiments with simulated ErrP oracles."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options."""
    parser.add_argument(
        "--task",
        choices=("irl", "rl", "online", "closed-loop"),
        default="irl",
        help="irl: the report's IRL tables; rl: plain Q-learning with the distance model; "
        "online: watched-moves online IRL (value iteration on an ErrP memory); closed-loop: "
        "synthetic subject -> calibrated decoder -> online IRL at CPU speed. Default irl.",
    )
    parser.add_argument(
        "--trajectory", type=int, default=1, help="demonstrated trajectory id (1, 2, 3)"
    )
    parser.add_argument(
        "--trajectories",
        metavar="FILE",
        default=None,
        help="TOML file with the demonstrations (default: the packaged trajectories.toml)",
    )
    parser.add_argument(
        "--errp",
        action="append",
        metavar="none|ACC|SENS/SPEC",
        help="condition, repeatable: none (no ErrP feature), an accuracy 1.0/0.9/0.8/0.7, or "
        "sensitivity/specificity such as 0.7/0.9. Default: none and 1.0.",
    )
    parser.add_argument("--runs", type=int, default=40, help="runs per condition (default 40)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--algorithm", choices=("projection", "max-margin"), default="projection")
    parser.add_argument(
        "--solver",
        choices=("qlearning", "value-iteration"),
        default="qlearning",
        help="inner RL solver of --task irl (default qlearning, as in the report)",
    )
    parser.add_argument(
        "--errp-feature",
        choices=("naive", "mean", "vote"),
        default=None,
        help="how decoded ErrPs become the feature: naive (the report's bit, default for irl), "
        "mean (running mean per pair), vote (majority per pair, default for online)",
    )
    parser.add_argument("--gamma", type=float, default=0.9, help="discount (default 0.9)")
    parser.add_argument(
        "--epsilon", type=float, default=0.05, help="IRL stops when t <= epsilon (default 0.05)"
    )
    parser.add_argument(
        "--max-iterations",
        type=int,
        default=1000,
        help="IRL iterations per run at most (rl: episodes); default 1000",
    )
    parser.add_argument(
        "--max-rollout-moves",
        type=int,
        default=None,
        help="moves per evaluation rollout at most (default 50; online 30)",
    )
    parser.add_argument(
        "--jobs", type=int, default=-1, help="parallel workers (default -1: all cores)"
    )
    parser.add_argument(
        "--backend",
        default="loky",
        help="joblib backend: loky (default), threading, multiprocessing, dask, ray",
    )
    parser.add_argument("--out", default="runs/simulate", help="output folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from app.commands.simulate_closed_loop import add_arguments as closed_loop_arguments

    closed_loop_arguments(parser)


def _register_backend(name: str) -> None:
    """Make cluster backends known to joblib (they register themselves on import)."""
    from app.errors import UserError

    if name == "dask":
        try:
            import distributed  # noqa: F401  (registers joblib's "dask" backend)
        except ImportError:
            raise UserError(
                "--backend dask needs dask.distributed: pip install 'dask[distributed]' and "
                "start a Client (or DASK_SCHEDULER_ADDRESS)"
            ) from None
    elif name == "ray":
        try:
            from ray.util.joblib import register_ray
        except ImportError:
            raise UserError("--backend ray needs ray: pip install 'ray[default]'") from None
        register_ray()
    from joblib.parallel import BACKENDS

    if name not in BACKENDS:
        known = ", ".join(sorted(set(BACKENDS) | {"dask", "ray"}))
        raise UserError(f"--backend {name!r} is not a joblib backend: use one of {known}")


def run(args: argparse.Namespace) -> int:
    """Run every (condition, run), then write the summary, table and figure."""
    import json
    import time
    from pathlib import Path

    from joblib import Parallel, delayed, parallel_config
    from tqdm import tqdm

    from agent.demonstrations import load_trajectory
    from agent.errp_models import parse_decoder
    from agent.experiment import (
        ExperimentConfig,
        condition_label,
        markdown_table,
        plot_convergence,
        run_one,
        summarize,
    )
    from app.errors import UserError

    if args.task == "closed-loop":
        from app.commands.simulate_closed_loop import run_command

        return run_command(args)
    conditions = tuple(parse_decoder(e) for e in (args.errp or ["none", "1.0"]))
    labels = [condition_label(c) for c in conditions]
    if len(set(labels)) != len(labels):
        raise UserError(f"--errp conditions repeat ({', '.join(labels)}): give each once")
    if args.max_iterations < 1:
        raise UserError(f"--max-iterations {args.max_iterations} must be at least 1")
    if args.jobs == 0:
        raise UserError("--jobs 0 runs nothing: use -1 for all cores or a positive count")
    if not 0 < args.gamma < 1:
        raise UserError(f"--gamma {args.gamma} must be in (0, 1)")
    if args.epsilon <= 0:
        raise UserError(f"--epsilon {args.epsilon} must be positive")
    rollout = args.max_rollout_moves or (30 if args.task == "online" else 50)
    if rollout < 1:
        raise UserError(f"--max-rollout-moves {rollout} must be at least 1")
    feature = args.errp_feature or ("vote" if args.task == "online" else "naive")
    config = ExperimentConfig(
        task=args.task,
        trajectory=args.trajectory,
        conditions=conditions,
        runs=args.runs,
        seed=args.seed,
        algorithm=args.algorithm,
        solver=args.solver,
        errp_feature=feature,
        gamma=args.gamma,
        epsilon=args.epsilon,
        max_iterations=args.max_iterations,
        max_rollout_moves=rollout,
        trajectories_path=args.trajectories,
    )
    if args.task != "rl":
        load_trajectory(args.trajectory, path=args.trajectories)  # fail fast, one line
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create --out {out}: {exc.strerror}") from None

    tasks = [(c, r) for c in conditions for r in range(args.runs)]
    _register_backend(args.backend)
    t0 = time.perf_counter()
    with parallel_config(backend=args.backend, n_jobs=args.jobs):
        gen = Parallel(return_as="generator")(delayed(run_one)(config, c, r) for c, r in tasks)
        results = list(
            tqdm(gen, total=len(tasks), desc="runs", unit="run", disable=args.no_progress)
        )
    elapsed = time.perf_counter() - t0
    records: dict[str, list[dict]] = {label: [] for label in labels}
    for (c, _), rec in zip(tasks, results, strict=True):
        records[condition_label(c)].append(rec)

    summary = summarize(config, records, elapsed_s=elapsed)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    table = markdown_table(summary)
    (out / "summary.md").write_text(table, encoding="utf-8")
    (out / "runs.json").write_text(json.dumps(records) + "\n", encoding="utf-8")
    png = plot_convergence(summary, records, out / "convergence.png")
    print(table)
    print(f"{len(tasks)} runs in {elapsed:.1f} s; wrote {out / 'summary.json'}, {png}")
    return 0
