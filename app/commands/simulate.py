"""``errp-irl simulate``: reproduce the seed report's IRL (and plain-RL) experiments.

Runs are independent and parallelised with joblib (``--jobs``, ``--backend``); results go
to ``OUT/summary.json``, ``OUT/summary.md``, ``OUT/runs.json`` and ``OUT/convergence.png``.
"""

from __future__ import annotations

import argparse

HELP = "reproduce the report's IRL/RL experiments with simulated ErrP oracles"


def _trajectory_id(text: str) -> int | str:
    """``--trajectory`` value: a number, or a short name such as ``3x``."""
    t = text.strip()
    return int(t) if t.isdigit() else t


#: The tasks of ``--task``.
TASKS = ("irl", "rl", "online", "closed-loop")

#: Which tasks read each flag (beyond ``--task``); a flag given to another task is refused.
FLAG_TASKS: dict[str, tuple[str, ...]] = {
    "trajectory": ("irl", "online", "closed-loop"),
    "trajectories": ("irl", "online", "closed-loop"),
    "errp": ("irl", "rl", "online"),
    "runs": TASKS,
    "seed": TASKS,
    "algorithm": ("irl", "online", "closed-loop"),
    "world": ("irl", "online"),
    "features": ("irl", "online"),
    "solver": ("irl",),
    "errp_feature": ("irl", "online"),
    "errp_belief": ("online",),
    "demo_corruption": ("irl", "online"),
    "intended": ("irl", "online"),
    "watched_budget": ("online", "closed-loop"),
    "rate_probes": ("online", "closed-loop"),
    "qlearning_patience": ("irl",),
    "gamma": TASKS,
    "epsilon": ("irl", "online", "closed-loop"),
    "max_iterations": TASKS,
    "max_rollout_moves": ("irl", "online", "closed-loop"),
    "jobs": TASKS,
    "backend": TASKS,
    "out": TASKS,
    "overwrite": TASKS,
    "no_progress": ("irl", "rl", "online"),
    "snr": ("closed-loop",),
    "channels": ("closed-loop",),
    "calibration_moves": ("closed-loop",),
    "calibration_errors": ("closed-loop",),
    "evidence": ("closed-loop",),
    "coadapt": ("closed-loop",),
    "permutations": ("closed-loop",),
    "subject_recordings": ("closed-loop",),
    "error_marker": ("closed-loop",),
    "correct_marker": ("closed-loop",),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the command's options (a flag not given is ``None``: the task's default)."""
    from agent.basis_features import FEATURE_KINDS
    from agent.experiment import IRL_ROLLOUT_CAP, SOLVERS, ExperimentConfig
    from agent.settings import ALGORITHMS, DEFAULTS
    from agent.world_runs import MAXENT_ALGORITHMS
    from agent.worlds import PACKAGED_WORLDS

    exp = ExperimentConfig
    parser.add_argument(
        "--task",
        choices=TASKS,
        default="irl",
        help="irl: the report's IRL tables; rl: plain Q-learning with the distance model; "
        "online: watched-moves online IRL (value iteration on an ErrP memory); closed-loop: "
        "synthetic subject -> calibrated decoder -> online IRL at CPU speed (default irl); "
        "a flag the task does not read is refused",
    )
    parser.add_argument(
        "--trajectory",
        type=_trajectory_id,
        default=None,
        help=f"demonstrated trajectory id (1, 2, 3, 3x packaged; default {exp.trajectory})",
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
        "sensitivity/specificity such as 0.7/0.9 (default: none and 1.0)",
    )
    parser.add_argument(
        "--runs", type=int, default=None, help=f"runs per condition (default {exp.runs})"
    )
    parser.add_argument("--seed", type=int, default=None, help=f"base seed (default {exp.seed})")
    parser.add_argument(
        "--world",
        default=None,
        metavar="NAME|FILE",
        help=f"{', '.join(PACKAGED_WORLDS)} or a world TOML file (default report: the "
        "report's 10x10 grid; docs/agent.md, 'Worlds')",
    )
    parser.add_argument(
        "--features",
        choices=FEATURE_KINDS,
        default=None,
        help="feature set instead of the world's (report: one-hot x, y, action; rbf: radial "
        "basis functions over (x, y); tabular: one per cell); the ErrP feature is always added",
    )
    parser.add_argument(
        "--algorithm",
        choices=(*ALGORITHMS, *MAXENT_ALGORITHMS),
        default=None,
        help=f"IRL method (default {DEFAULTS.algorithm}): projection or max-margin (Abbeel & "
        "Ng, the report), maxent (maximum causal entropy, linear reward) or deep-maxent "
        "(MLP reward)",
    )
    parser.add_argument(
        "--solver",
        choices=SOLVERS,
        default=None,
        help=f"inner RL solver of projection/max-margin (default {exp.solver}, as in the "
        "report): tabular qlearning or value-iteration, fitted-q or lspi (linear value "
        "approximation on RBFs), mlp-q (neural, needs the deep extra)",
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
        default=None,
        metavar="P",
        help="replace a share P of the demonstration's moves by detours (seeded); the "
        f"simulated person still intends the original trajectory (default {exp.demo_corruption:g})",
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
        default=None,
        metavar="N",
        help=f"online, closed-loop: stop a run after N watched moves (default "
        f"{DEFAULTS.watched_budget})",
    )
    parser.add_argument(
        "--rate-probes",
        action="store_true",
        default=None,
        help="online, closed-loop: the learner may add one move off the demonstration to a "
        "rollout for what it tells about the decoder's rates (off by default; see "
        "docs/agent.md, 'Rate probes')",
    )
    parser.add_argument(
        "--qlearning-patience",
        type=int,
        default=None,
        metavar="N",
        help="the Q-learning inner solver stops after N episodes with an unchanged greedy "
        f"rollout (default {exp.qlearning_patience}; 200 matches the report's no-ErrP row best)",
    )
    parser.add_argument(
        "--gamma",
        type=float,
        default=None,
        help=f"discount (default: the world's; {DEFAULTS.gamma} on the report's grid)",
    )
    parser.add_argument(
        "--epsilon",
        type=float,
        default=None,
        help=f"IRL stops when t <= epsilon (default {DEFAULTS.epsilon})",
    )
    parser.add_argument(
        "--max-iterations",
        type=int,
        default=None,
        help=f"IRL iterations per run at most (rl: episodes); default {DEFAULTS.max_iterations}",
    )
    parser.add_argument(
        "--max-rollout-moves",
        type=int,
        default=None,
        help=f"moves per evaluation rollout at most (default {IRL_ROLLOUT_CAP}; online and "
        "closed-loop: the demonstration's length + 5, the rule the session uses)",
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
    parser.add_argument(
        "--no-progress", action="store_const", const=True, default=None, help="no progress bar"
    )
    from app.commands.simulate_closed_loop import add_arguments as closed_loop_arguments

    closed_loop_arguments(parser)


def refuse_foreign_flags(args: argparse.Namespace) -> None:
    """One line for a flag the chosen task does not read (instead of ignoring it)."""
    from app.errors import UserError

    for dest, tasks in FLAG_TASKS.items():
        value = getattr(args, dest)
        if value is None or args.task in tasks or dest in _ALWAYS_SET:
            continue
        flag = "--" + dest.replace("_", "-")
        raise UserError(
            f"{flag} does not apply to --task {args.task}: it applies to --task {' / '.join(tasks)}"
        )


#: Flags with a value whether given or not (argparse defaults); every task reads them.
_ALWAYS_SET = frozenset({"jobs", "backend", "out", "overwrite"})


def experiment_config(args: argparse.Namespace):
    """The :class:`agent.experiment.ExperimentConfig` of ``--task irl|rl|online``."""
    from agent.decoder_belief import parse_belief
    from agent.errp_models import parse_decoder
    from agent.experiment import ExperimentConfig, condition_label
    from agent.world_runs import MAXENT_ALGORITHMS, cached_world
    from app.commands.shared import irl_settings
    from app.errors import UserError

    spec = cached_world(args.world or "report")  # a bad name or file fails here, in one line
    method = args.algorithm if args.algorithm in MAXENT_ALGORITHMS else None
    settings_args = argparse.Namespace(**vars(args))
    if method is not None:
        settings_args.algorithm = None  # the settings name Abbeel & Ng's algorithms only
    if args.gamma is None and not spec.is_report:
        settings_args.gamma = spec.gamma
    if args.task == "rl" and (args.world is not None or method is not None):
        raise UserError("--task rl is the report's plain Q-learning: drop --world/--algorithm")
    if method is not None and args.solver is not None:
        raise UserError(
            f"--solver is the inner solver of projection/max-margin; --algorithm {method} "
            "plans with its own soft value iteration: drop --solver"
        )
    if args.solver == "mlp-q":
        try:
            import torch  # noqa: F401
        except ImportError:
            raise UserError("--solver mlp-q needs PyTorch: pip install 'errp-irl[deep]'") from None
    conditions = tuple(parse_decoder(e) for e in (args.errp or ["none", "1.0"]))
    labels = [condition_label(c) for c in conditions]
    if len(set(labels)) != len(labels):
        raise UserError(f"--errp conditions repeat ({', '.join(labels)}): give each once")
    feature = args.errp_feature or ("evidence" if args.task == "online" else "naive")
    learner_flags = (args.errp_belief, args.watched_budget, args.rate_probes)
    if any(v is not None for v in learner_flags) and feature != "evidence":
        raise UserError(
            "--errp-belief, --watched-budget and --rate-probes apply to the online learner: use "
            "--task online (with the default --errp-feature evidence)"
        )
    given = {
        "trajectory": args.trajectory,
        "runs": args.runs,
        "seed": args.seed,
        "solver": args.solver,
        "trajectories_path": args.trajectories,
        "qlearning_patience": args.qlearning_patience,
        "demo_corruption": args.demo_corruption,
        "intended_path": args.intended,
    }
    return ExperimentConfig(
        task=args.task,
        conditions=conditions,
        errp_feature=feature,
        irl=irl_settings(settings_args),
        world=args.world or "report",
        features=args.features,
        method=method,
        belief=parse_belief(args.errp_belief) if args.errp_belief is not None else None,
        **{k: v for k, v in given.items() if v is not None},
    )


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


def register_backend(name: str) -> None:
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

    from agent.demonstrations import load_trajectory
    from agent.experiment import (
        condition_label,
        markdown_table,
        plot_convergence,
        run_one,
        summarize,
    )
    from agent.world_runs import cached_world
    from app.errors import UserError
    from app.outputs import staged
    from app.session.folder import SessionFolder

    refuse_foreign_flags(args)
    # An earlier run's results are never replaced by accident (as demo and session refuse).
    folder = SessionFolder(args.out, overwrite=args.overwrite, kind="simulation")
    if args.jobs == 0:
        raise UserError("--jobs 0 runs nothing: use -1 for all cores or a positive count")
    register_backend(args.backend)
    if args.task == "closed-loop":
        from app.commands.simulate_closed_loop import run_command

        return run_command(args)
    config = experiment_config(args)
    conditions = config.conditions
    labels = [condition_label(c) for c in conditions]
    if config.world != "report":
        cached_world(config.world).demonstration(config.trajectory)  # fail fast, one line
    elif args.task != "rl":
        load_trajectory(config.trajectory, path=args.trajectories)  # fail fast, one line
        if args.intended is not None:
            load_trajectory(config.trajectory, path=args.intended)
    out = folder.create()

    tasks = [(c, r) for c in conditions for r in range(config.runs)]
    t0 = time.perf_counter()
    jobs = worker_count(args.jobs, len(tasks), args.backend)
    with parallel_config(backend=args.backend, n_jobs=jobs):
        gen = Parallel(return_as="generator")(delayed(run_one)(config, c, r) for c, r in tasks)
        results = list(
            tqdm(gen, total=len(tasks), desc="runs", unit="run", disable=bool(args.no_progress))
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
