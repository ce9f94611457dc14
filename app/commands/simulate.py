"""``errp-irl simulate``: reproduce the seed report's IRL (and plain-RL) experiments.

Runs are independent and parallelised with joblib (``--jobs``, ``--backend``); results go
to ``OUT/summary.json``, ``OUT/summary.md``, ``OUT/runs.json`` and ``OUT/convergence.png``.
"""

from __future__ import annotations

import argparse

HELP = "Reproduce the report's IRL/RL experiments with simulated ErrP oracles."


def _trajectory_id(text: str) -> int | str:
    """``--trajectory`` value: a number, or a short name such as ``3x``."""
    t = text.strip()
    return int(t) if t.isdigit() else t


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
        "--trajectory",
        type=_trajectory_id,
        default=1,
        help="demonstrated trajectory id (1, 2, 3, 3x packaged)",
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
        choices=("naive", "mean", "vote", "evidence"),
        default=None,
        help="how decoded ErrPs become the feature: naive (the report's bit, default for irl), "
        "mean (running mean per pair), vote (majority per pair), evidence (posterior per "
        "pair with active re-tests and stop rules, default for online)",
    )
    parser.add_argument(
        "--errp-belief",
        metavar="ACC|SENS/SPEC",
        default=None,
        help="online: what the agent is told about its decoder, e.g. 0.8 or 0.9/0.7 "
        "(default: the true condition of each --errp)",
    )
    parser.add_argument(
        "--demo-corruption",
        type=float,
        default=0.0,
        metavar="P",
        help="replace a share P of the demonstration's moves by detours (seeded); the "
        "simulated person still intends the original trajectory (default 0)",
    )
    parser.add_argument(
        "--intended",
        metavar="FILE",
        default=None,
        help="TOML trajectories file whose --trajectory is what the person intends; the "
        "demonstration comes from --trajectories (or the packaged file)",
    )
    parser.add_argument(
        "--watched-budget",
        type=int,
        default=1500,
        metavar="N",
        help="online: stop a run after N watched moves (default 1500)",
    )
    parser.add_argument(
        "--qlearning-patience",
        type=int,
        default=20,
        metavar="N",
        help="the Q-learning inner solver stops after N episodes with an unchanged greedy "
        "rollout (default 20; 200 matches the report's no-ErrP row best)",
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
        help="moves per evaluation rollout at most (default 50; online: the demonstration's "
        "length + 5, the rule the session uses)",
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
    parser.add_argument(
        "--overwrite", action="store_true", help="replace a --out folder that holds files"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from app.commands.simulate_closed_loop import add_arguments as closed_loop_arguments

    closed_loop_arguments(parser)


#: joblib backends that run on this machine (their workers share its cores).
LOCAL_BACKENDS = ("loky", "threading", "multiprocessing", "sequential")


def worker_count(jobs: int, n_tasks: int, backend: str) -> int:
    """Workers to start: ``--jobs`` (negative: all cores but ``-jobs - 1``), never more than
    there are runs, nor (on a local backend) more than this machine has cores: ``--jobs 1000``
    started 966 processes."""
    import os

    cores = os.cpu_count() or 1
    wanted = jobs if jobs > 0 else max(1, cores + 1 + jobs)
    cap = min(n_tasks, cores) if backend in LOCAL_BACKENDS else n_tasks
    return max(1, min(wanted, cap))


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


def run(args: argparse.Namespace) -> int | dict:
    """Run every (condition, run), then write the summary, table and figure."""
    import json
    import time

    from joblib import Parallel, delayed, parallel_config
    from tqdm import tqdm

    from agent.decoder_belief import parse_belief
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
    from app.outputs import staged
    from app.session.folder import SessionFolder

    # An earlier run's results are never replaced by accident (as demo and session refuse).
    folder = SessionFolder(args.out, overwrite=args.overwrite, kind="simulation")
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
    if args.max_rollout_moves is not None and args.max_rollout_moves < 1:
        raise UserError(f"--max-rollout-moves {args.max_rollout_moves} must be at least 1")
    feature = args.errp_feature or ("evidence" if args.task == "online" else "naive")
    belief = parse_belief(args.errp_belief) if args.errp_belief is not None else None
    if (belief is not None or args.watched_budget != 1500) and feature != "evidence":
        raise UserError(
            "--errp-belief and --watched-budget apply to the online learner: use "
            "--task online (with the default --errp-feature evidence)"
        )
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
        max_rollout_moves=args.max_rollout_moves,
        trajectories_path=args.trajectories,
        qlearning_patience=args.qlearning_patience,
        belief=belief,
        demo_corruption=args.demo_corruption,
        intended_path=args.intended,
        watched_budget=args.watched_budget,
    )
    if args.task != "rl":
        load_trajectory(args.trajectory, path=args.trajectories)  # fail fast, one line
        if args.intended is not None:
            load_trajectory(args.trajectory, path=args.intended)
    out = folder.create()

    tasks = [(c, r) for c in conditions for r in range(args.runs)]
    _register_backend(args.backend)
    t0 = time.perf_counter()
    jobs = worker_count(args.jobs, len(tasks), args.backend)
    with parallel_config(backend=args.backend, n_jobs=jobs):
        gen = Parallel(return_as="generator")(delayed(run_one)(config, c, r) for c, r in tasks)
        results = list(
            tqdm(gen, total=len(tasks), desc="runs", unit="run", disable=args.no_progress)
        )
    elapsed = time.perf_counter() - t0
    records: dict[str, list[dict]] = {label: [] for label in labels}
    for (c, _), rec in zip(tasks, results, strict=True):
        records[condition_label(c)].append(rec)

    summary = summarize(config, records, elapsed_s=elapsed)
    table = markdown_table(summary)
    names = ("summary.json", "summary.md", "runs.json", "convergence.png")
    # All four files of a run, or none of them (Ctrl-C, SIGTERM, a full disk).
    with staged(*(out / n for n in names)) as (tmp_summary, tmp_table, tmp_runs, tmp_png):
        tmp_summary.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        tmp_table.write_text(table, encoding="utf-8")
        tmp_runs.write_text(json.dumps(records) + "\n", encoding="utf-8")
        plot_convergence(summary, records, tmp_png)
    png = out / "convergence.png"
    print(table)
    print(f"{len(tasks)} runs in {elapsed:.1f} s; wrote {out / 'summary.json'}, {png}")
    return summary
