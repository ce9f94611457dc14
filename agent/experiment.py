"""Experiment runner behind ``errp-irl simulate``: independent runs, summary, table, figure.

A run is identified by (seed, task, trajectory, condition label, run index); its random
streams are derived from exactly that, so a run's result does not depend on which other
conditions or how many workers the command had. :func:`run_one` returns plain Python data
(cheap to send back from joblib workers).
"""

from __future__ import annotations

import math
import warnings
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from agent.decoder_belief import DecoderBelief
from agent.errors import AgentInputError
from agent.errp_feature import ErrPMemory, MajorityErrPFeature, NaiveErrPFeature
from agent.errp_models import DecoderSpec, DistanceErrPModel, TrajectoryErrPModel
from agent.gridworld import GridWorld
from agent.irl import IRLLoop, drive, run_irl
from agent.online import rollout_cap
from agent.qlearning import QLearningSolver
from agent.rl_task import run_rl
from agent.settings import IRLSettings
from agent.value_iteration import ValueIterationSolver

TASKS = ("irl", "rl", "online")
SOLVERS = ("qlearning", "value-iteration", "fitted-q", "lspi", "mlp-q")
ERRP_FEATURES = ("naive", "mean", "vote", "evidence")
#: ``irl`` task: moves of one evaluation rollout at most, unless the settings cap them.
IRL_ROLLOUT_CAP = 50


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines an experiment (all conditions, all runs).

    Attributes
    ----------
    task : {"irl", "rl", "online"}
        ``irl``: the report's IRL tables; ``rl``: plain Q-learning with the distance model;
        ``online``: the watched-moves online IRL (value iteration on an ErrP memory).
    trajectory : int or str
        Trajectory id (``3x`` is a name).
    conditions : tuple of (DecoderSpec or None)
        ``None`` is the no-ErrP baseline.
    runs, seed : int
    solver : {"qlearning", "value-iteration"}
    errp_feature : {"naive", "mean", "vote", "evidence"}
        How decoded ErrPs become the feature (``irl`` and ``online`` tasks); ``evidence``
        is the active online learner (:mod:`agent.online`), the others the plain loop.
    irl : IRLSettings
        Algorithm, gamma, epsilon, iterations (``rl``: episodes), rollout cap and watched
        budget (:mod:`agent.settings`). A rollout cap left unset is 50 for ``irl``, and for
        ``online`` the rule shared with the session (:func:`agent.online.rollout_cap`).
    trajectories_path : str, optional
        TOML file with the demonstrations (packaged file when ``None``).
    qlearning_patience : int
        The Q-learning inner solver stops once its greedy rollout has been unchanged for
        this many episodes (``--qlearning-patience``; it decides the no-ErrP row).
    belief : DecoderBelief, optional
        What the online learner is told about its decoder (``--errp-belief``); ``None``:
        the true condition.
    demo_corruption : float
        Share of the demonstration's moves replaced by detours (``--demo-corruption``);
        the simulated person still intends the uncorrupted trajectory.
    intended_path : str, optional
        TOML file whose trajectory ``trajectory`` is what the person intends
        (``--intended``); the demonstration is then the (other) given one.
    world : str
        ``report`` (the report's grid and trajectories file), a packaged world (``maze50``,
        ``open200``, ``reach``) or a world TOML file (:mod:`agent.worlds`).
    features : str, optional
        Feature set overriding the world's (:data:`agent.basis_features.FEATURE_KINDS`).
    method : str, optional
        ``maxent`` or ``deep-maxent`` (:mod:`agent.maxent`) instead of ``irl.algorithm``.
    """

    task: str = "irl"
    trajectory: int | str = 1
    conditions: tuple[DecoderSpec | None, ...] = (None, DecoderSpec())
    runs: int = 40
    seed: int = 0
    solver: str = "qlearning"
    errp_feature: str = "naive"
    irl: IRLSettings = field(default_factory=IRLSettings)
    trajectories_path: str | None = None
    qlearning_patience: int = 20
    belief: DecoderBelief | None = None
    demo_corruption: float = 0.0
    intended_path: str | None = None
    world: str = "report"
    features: str | None = None
    method: str | None = None

    @property
    def algorithm(self) -> str:
        """The IRL method: ``method`` when set, else the settings' algorithm."""
        return self.method or self.irl.algorithm

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise AgentInputError(f"task {self.task!r} is unknown: use one of {', '.join(TASKS)}")
        if self.solver not in SOLVERS:
            raise AgentInputError(
                f"solver {self.solver!r} is unknown: use one of {', '.join(SOLVERS)}"
            )
        if self.method not in (None, "maxent", "deep-maxent"):
            raise AgentInputError(
                f"method {self.method!r} is unknown: use maxent or deep-maxent (or none)"
            )
        if self.errp_feature not in ERRP_FEATURES:
            raise AgentInputError(
                f"ErrP feature {self.errp_feature!r} is unknown: use one of "
                f"{', '.join(ERRP_FEATURES)}"
            )
        if self.errp_feature == "evidence" and self.task != "online":
            raise AgentInputError(
                "--errp-feature evidence is the online learner: use it with --task online"
            )
        if self.qlearning_patience < 1:
            raise AgentInputError(
                f"--qlearning-patience {self.qlearning_patience} must be at least 1"
            )
        if not 0.0 <= self.demo_corruption <= 1.0:
            raise AgentInputError(
                f"--demo-corruption {self.demo_corruption} is not a share in [0, 1]"
            )
        if self.runs < 1:
            raise AgentInputError(f"--runs {self.runs} must be at least 1")
        if self.seed < 0:
            raise AgentInputError(f"--seed {self.seed} must be non-negative")
        if not self.conditions:
            raise AgentInputError("give at least one --errp condition")


def condition_label(cond: DecoderSpec | None) -> str:
    """``"none"``, ``"0.9"`` or ``"0.7/0.95"``."""
    return "none" if cond is None else cond.label


def run_seeds(
    config: ExperimentConfig, cond: DecoderSpec | None, run: int
) -> np.random.SeedSequence:
    """The seed sequence of one run (independent of the other conditions and of workers)."""
    key = zlib.crc32(f"{config.task}|{config.trajectory}|{condition_label(cond)}".encode())
    return np.random.SeedSequence([config.seed, key, run])


def _feature(name: str, world: GridWorld, prior: float):
    if name == "naive":
        return NaiveErrPFeature(world.n_states, world.n_actions)
    if name == "mean":
        return ErrPMemory(world.n_states, world.n_actions, prior=prior)
    return MajorityErrPFeature(world.n_states, world.n_actions, prior=prior)


def run_one(config: ExperimentConfig, cond: DecoderSpec | None, run: int) -> dict:
    """Execute one run; return a JSON-ready record.

    Keys: ``converged``, ``iterations``, ``timesteps``, ``watched_moves``,
    ``reproduces_demo``, ``t_history`` (``rl``: episode lengths), ``weights``,
    ``feature_names``.
    """
    from agent.demonstrations import corrupt_demonstration, load_trajectory
    from agent.world_runs import needs_world_runs, run_world_one

    if config.task != "rl" and needs_world_runs(config):
        return run_world_one(config, cond, run)
    world = GridWorld()
    agent_ss, source_ss = run_seeds(config, cond, run).spawn(2)
    rng = np.random.default_rng(agent_ss)
    src_rng = np.random.default_rng(source_ss)
    kwargs = {}
    if cond is not None:
        kwargs = {"sensitivity": cond.sensitivity, "specificity": cond.specificity, "rng": src_rng}
    if config.task == "rl":
        source = DistanceErrPModel(world, **kwargs) if cond is not None else None
        rec = run_rl(
            world, source, rng=rng, gamma=config.irl.gamma, max_episodes=config.irl.max_iterations
        )
        return {
            "converged": rec.converged,
            "iterations": rec.episodes,
            "timesteps": rec.env_steps,
            "watched_moves": rec.env_steps,
            "reproduces_demo": rec.converged,
            "t_history": [float(n) for n in rec.episode_lengths],
            "weights": [],
            "feature_names": [],
        }
    demo = load_trajectory(config.trajectory, world, config.trajectories_path)
    intended = demo
    if config.intended_path is not None:
        intended = load_trajectory(config.trajectory, world, config.intended_path)
    elif config.demo_corruption > 0:
        corrupt_ss = run_seeds(config, cond, run).spawn(3)[2]
        demo = corrupt_demonstration(
            intended, config.demo_corruption, world, np.random.default_rng(corrupt_ss)
        )
    source = TrajectoryErrPModel(world, [intended], **kwargs) if cond is not None else None
    if config.task == "online" and cond is not None and config.errp_feature == "evidence":
        return _run_online(config, cond, world, demo, intended, source, rng)
    loop_kwargs = {
        "algorithm": config.irl.algorithm,
        "gamma": config.irl.gamma,
        "epsilon": config.irl.epsilon,
        "max_iterations": config.irl.max_iterations,
        "max_rollout_moves": config.irl.max_rollout_moves
        or (rollout_cap([demo]) if config.task == "online" else IRL_ROLLOUT_CAP),
    }
    feature = (
        _feature(config.errp_feature, world, prior=config.irl.prior) if cond is not None else None
    )
    if config.task == "online":
        loop = IRLLoop(
            world,
            [demo],
            rng=rng,
            use_errp=cond is not None,
            errp_feature=feature,
            solver=ValueIterationSolver(),
            **loop_kwargs,
        )
        record = drive(loop, source)
    else:
        solver = (
            QLearningSolver(patience=config.qlearning_patience)
            if config.solver == "qlearning"
            else ValueIterationSolver()
        )
        record = run_irl(
            world, [demo], source, rng=rng, solver=solver, errp_feature=feature, **loop_kwargs
        )
    return {
        "converged": record.converged,
        "iterations": record.iterations,
        "timesteps": record.env_steps,
        "watched_moves": record.watched_moves,
        "reproduces_demo": record.reproduces_demo,
        "t_history": [float(t) for t in record.t_history],
        "weights": [float(w) for w in record.weights],
        "feature_names": list(record.feature_names),
    }


def _run_online(config, cond, world, demo, intended, source, rng) -> dict:
    """One run of the active online learner (evidence memory); see :func:`run_one`."""
    from agent.demonstrations import loop_erased
    from agent.online import OnlineIRL, run_online

    belief = config.belief or DecoderBelief(cond.sensitivity, cond.specificity)
    irl = OnlineIRL.from_settings(world, [demo], config.irl, belief=belief, rng=rng)
    res = run_online(irl, source)
    return {
        "converged": res.converged,
        "iterations": res.iterations,
        "timesteps": res.watched_moves,
        "watched_moves": res.watched_moves,
        "reproduces_demo": res.final_path == list(demo.pairs),
        "follows_intended": res.final_path == list(intended.pairs),
        # What a stationary policy can follow of the intended path (its loops cut out).
        "follows_reachable": res.final_path == list(loop_erased(intended, world).pairs),
        "stop_reason": res.stop_reason,
        "belief_used": belief.label,
        "belief_final": res.belief.label,
        "t_history": [float(t) for t in res.t_history],
        "weights": [float(w) for w in res.weights],
        "feature_names": list(irl.feature_names),
    }


def _mean_std(values: Sequence[float]) -> tuple[float | None, float | None]:
    """Mean and sample standard deviation (ddof=1); ``None`` where undefined."""
    if not values:
        return None, None
    a = np.asarray(values, dtype=float)
    std = float(a.std(ddof=1)) if a.size > 1 else None
    return float(a.mean()), std


def _welch(a: Sequence[float], b: Sequence[float]) -> float | None:
    """Two-sided Welch t-test p-value; ``None`` when either side has < 2 values or no spread."""
    from scipy.stats import ttest_ind

    if len(a) < 2 or len(b) < 2:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = float(ttest_ind(a, b, equal_var=False).pvalue)
    return None if math.isnan(p) else p


@dataclass
class ConditionSummary:
    """Aggregates of one condition (means/stds over converged runs)."""

    errp: str | float
    runs: int
    converged: int
    iterations_mean: float | None
    iterations_std: float | None
    timesteps_mean: float | None
    timesteps_std: float | None
    reproduces_demo: int
    top_weights: list
    top_weights_l1: list = field(default_factory=list)
    sensitivity: float | None = None
    specificity: float | None = None
    watched_moves_mean: float | None = None
    watched_moves_std: float | None = None
    t_final_median: float | None = None
    label: str = ""
    succeeded: int = 0
    follows_intended: int = 0
    watched_moves_p90: float | None = None
    watched_moves_success_mean: float | None = None
    stalled: int = 0
    budget_exhausted: int = 0
    belief: str | None = None
    extra: dict = field(default_factory=dict)


def _top(mean_w: np.ndarray, names: Sequence[str], k: int = 5) -> list:
    """The ``k`` features of largest |mean weight| as ``[name, weight]`` pairs."""
    order = np.argsort(-np.abs(mean_w), kind="stable")[:k]
    return [[names[i], round(float(mean_w[i]), 4)] for i in order]


def summarize_condition(cond: DecoderSpec | None, records: Sequence[dict]) -> ConditionSummary:
    """Summary of one condition's runs."""
    conv = [r for r in records if r["converged"]]
    it_m, it_s = _mean_std([r["iterations"] for r in conv])
    ts_m, ts_s = _mean_std([r["timesteps"] for r in conv])
    wm_m, wm_s = _mean_std([r["watched_moves"] for r in conv])
    top: list = []
    top_l1: list = []
    pool = conv or list(records)
    if pool and pool[0]["weights"]:
        # The report ranks features by the mean weight over its 40 runs; its constraint is
        # ‖w‖₁ ≤ 1, so the same ranking is also given with every run's w scaled to ‖w‖₁ = 1.
        w = np.asarray([r["weights"] for r in pool], dtype=float)
        names = pool[0]["feature_names"]
        top = _top(np.mean(w, axis=0), names)
        l1 = np.abs(w).sum(axis=1, keepdims=True)
        top_l1 = _top(np.mean(w / np.where(l1 > 0, l1, 1.0), axis=0), names)
    if cond is None:
        errp: str | float = "none"
    elif cond.is_symmetric:
        errp = cond.sensitivity
    else:
        errp = cond.label
    finals = [r["t_history"][-1] for r in records if r["t_history"]]
    # Success: converged and the final policy follows what the person intends (the
    # demonstration itself unless it was corrupted or an intended path was given), as far
    # as a stationary policy can: a self-crossing path with its loop cut out.
    target = "follows_reachable" if any("follows_reachable" in r for r in records) else None
    ok = [r for r in conv if r.get(target or "reproduces_demo")]
    watched = [r["watched_moves"] for r in records]
    beliefs = sorted({r["belief_used"] for r in records if r.get("belief_used")})
    return ConditionSummary(
        errp=errp,
        runs=len(records),
        converged=len(conv),
        iterations_mean=it_m,
        iterations_std=it_s,
        timesteps_mean=ts_m,
        timesteps_std=ts_s,
        reproduces_demo=sum(bool(r["reproduces_demo"]) for r in records),
        top_weights=top,
        top_weights_l1=top_l1,
        sensitivity=None if cond is None else cond.sensitivity,
        specificity=None if cond is None else cond.specificity,
        watched_moves_mean=wm_m,
        watched_moves_std=wm_s,
        t_final_median=float(np.median(finals)) if finals else None,
        label=condition_label(cond),
        succeeded=len(ok),
        follows_intended=sum(bool(r.get("follows_intended")) for r in records),
        watched_moves_p90=float(np.percentile(watched, 90)) if watched else None,
        watched_moves_success_mean=_mean_std([r["watched_moves"] for r in ok])[0],
        stalled=sum(r.get("stop_reason") == "stalled" for r in records),
        budget_exhausted=sum(r.get("stop_reason") == "budget" for r in records),
        belief=beliefs[0] if len(beliefs) == 1 else (", ".join(beliefs) or None),
    )


def summarize(
    config: ExperimentConfig, records: dict[str, list[dict]], elapsed_s: float | None = None
) -> dict:
    """The ``summary.json`` content for all conditions.

    ``ttest`` compares the first ErrP condition against ``none`` (Welch, converged runs);
    its values are ``null`` when either side lacks two converged runs.
    """
    conds = [summarize_condition(c, records[condition_label(c)]) for c in config.conditions]
    ttest = {"against": None, "iterations_p": None, "timesteps_p": None}
    labels = [condition_label(c) for c in config.conditions]
    if "none" in labels:
        first = next((c for c in config.conditions if c is not None), None)
        if first is not None:
            base = [r for r in records["none"] if r["converged"]]
            other = [r for r in records[condition_label(first)] if r["converged"]]
            ttest = {
                "against": condition_label(first),
                "iterations_p": _welch(
                    [r["iterations"] for r in other], [r["iterations"] for r in base]
                ),
                "timesteps_p": _welch(
                    [r["timesteps"] for r in other], [r["timesteps"] for r in base]
                ),
            }
    out = {
        "trajectory": config.trajectory if config.task != "rl" else None,
        "task": config.task,
        "algorithm": config.irl.algorithm,
        "solver": "qlearning"
        if config.task == "rl"
        else ("value-iteration" if config.task == "online" else config.solver),
        "errp_feature": config.errp_feature,
        "gamma": config.irl.gamma,
        "epsilon": config.irl.epsilon,
        "max_iterations": config.irl.max_iterations,
        "seed": config.seed,
        "qlearning_patience": config.qlearning_patience,
        "belief": config.belief.label if config.belief is not None else "true condition",
        "demo_corruption": config.demo_corruption,
        "intended": config.intended_path,
        "watched_budget": config.irl.watched_budget,
        "conditions": [asdict(c) for c in conds],
        "ttest": ttest,
    }
    if config.world != "report" or config.features is not None or config.method is not None:
        out["world"] = config.world
        out["features"] = config.features
        out["algorithm"] = config.algorithm
    for c in out["conditions"]:
        c.pop("extra", None)
    if elapsed_s is not None:
        out["elapsed_s"] = round(float(elapsed_s), 3)
    return out


def display_name(c: dict) -> str:
    """``No ErrP``, ``ErrP 90%`` or ``ErrP sens 70% / spec 90%`` for a condition summary."""
    if c["errp"] == "none":
        return "No ErrP"
    if c["sensitivity"] == c["specificity"]:
        return f"ErrP {c['sensitivity']:.0%}"
    return f"ErrP sens {c['sensitivity']:.0%} / spec {c['specificity']:.0%}"


def _fmt(v: float | None, digits: int = 2) -> str:
    return "—" if v is None else f"{v:,.{digits}f}"


def markdown_table(summary: dict) -> str:
    """A Markdown table in the shape of the report's (means ± std over converged runs)."""
    task = summary["task"]
    it_name = "episodes" if task == "rl" else "IRL iterations"
    ts_name = "watched moves" if task == "online" else "total timesteps"
    title = (
        "Plain RL (distance model)"
        if task == "rl"
        else f"Trajectory {summary['trajectory']} ({task}, {summary['algorithm']}, "
        f"{summary['solver']}, ErrP feature {summary['errp_feature']})"
    )
    if task == "online" and summary["errp_feature"] == "evidence":
        return _online_table(summary, title)
    lines = [
        f"**{title}** — means and stds over converged runs",
        "",
        f"| ErrP | converged | {it_name} mean | std | {ts_name} mean | std "
        "| reproduces demo | top-5 weights |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in summary["conditions"]:
        label = display_name(c)
        weights = ", ".join(f"{n} {w:+.3f}" for n, w in c["top_weights"])
        lines.append(
            f"| {label} | {c['converged']}/{c['runs']} | {_fmt(c['iterations_mean'])} | "
            f"{_fmt(c['iterations_std'])} | {_fmt(c['timesteps_mean'])} | "
            f"{_fmt(c['timesteps_std'])} | {c['reproduces_demo']}/{c['runs']} | {weights} |"
        )
    tt = summary["ttest"]
    if tt.get("against"):
        against = next(
            display_name(c) for c in summary["conditions"] if c["label"] == tt["against"]
        )

        def p(v: float | None) -> str:
            return "n/a" if v is None else f"{v:.1e}"

        lines += [
            "",
            f"Welch t-test, {against} vs no ErrP: p = {p(tt['iterations_p'])} "
            f"({it_name}), {p(tt['timesteps_p'])} ({ts_name}).",
        ]
    return "\n".join(lines) + "\n"


def _online_table(summary: dict, title: str) -> str:
    """The active online learner's table: success, watched moves, why runs stopped."""
    extra = []
    if summary.get("belief") not in (None, "true condition"):
        extra.append(f"agent told {summary['belief']}")
    if summary.get("demo_corruption"):
        extra.append(f"demonstration {summary['demo_corruption']:.0%} detours")
    if summary.get("intended"):
        extra.append(f"intended path from {summary['intended']}")
    note = f" ({'; '.join(extra)})" if extra else ""
    lines = [
        f"**{title}**{note} — success = converged and the final policy follows the intended "
        "path (the demonstration unless corrupted; with its loop cut out if it crosses "
        "itself, which no stationary policy can reproduce)",
        "",
        "| ErrP | succeeded | converged | reproduces demo | follows intended | "
        "watched moves mean (successful) | p90 (all runs) | stalled | budget | "
        "top-3 weights (L1) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in summary["conditions"]:
        n = c["runs"]
        weights = ", ".join(f"{k} {w:+.3f}" for k, w in (c.get("top_weights_l1") or [])[:3])
        lines.append(
            f"| {display_name(c)} | {c['succeeded']}/{n} | {c['converged']}/{n} | "
            f"{c['reproduces_demo']}/{n} | {c['follows_intended']}/{n} | "
            f"{_fmt(c['watched_moves_success_mean'], 0)} | {_fmt(c['watched_moves_p90'], 0)} | "
            f"{c['stalled']} | {c['budget_exhausted']} | {weights} |"
        )
    return "\n".join(lines) + "\n"


def plot_convergence(summary: dict, records: dict[str, list[dict]], path: str | Path) -> Path:
    """PNG of mean ± std of t per IRL iteration per condition (the report's figures 6–7).

    A run that stopped (converged) keeps its last t for the later iterations, so every
    curve averages over all runs of its condition. For ``--task rl`` the curve is the
    episode length per episode.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    for c in summary["conditions"]:
        label = c["label"]
        hist = [r["t_history"] for r in records[label] if r["t_history"]]
        if not hist:
            continue
        n = max(len(h) for h in hist)
        a = np.array([h + [h[-1]] * (n - len(h)) for h in hist])
        m, s = a.mean(axis=0), a.std(axis=0)
        x = np.arange(1, n + 1)
        name = display_name(c)
        line = ax.plot(x, m, label=f"{name} ({c['converged']}/{c['runs']} converged)")[0]
        ax.fill_between(x, np.maximum(m - s, 0), m + s, color=line.get_color(), alpha=0.2)
    ax.set_xscale("log")
    if summary["task"] == "rl":
        ax.set_xlabel("episode")
        ax.set_ylabel("episode length (steps)")
        ax.set_title("Plain Q-learning: episode length, mean ± std over runs")
    else:
        ax.set_xlabel("IRL iteration")
        ax.set_ylabel("t = ‖μ_E − μ̄‖₂")
        ax.axhline(summary["epsilon"], color="grey", lw=0.8, ls="--", label="ε")
        # Symmetric-log keeps the approach to ε visible (t reaches exactly 0 on convergence).
        ax.set_yscale("symlog", linthresh=summary["epsilon"])
        ax.set_ylim(bottom=0)
        ax.set_title(
            f"Trajectory {summary['trajectory']}: distance to the expert, mean ± std over runs"
        )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out)
    plt.close(fig)
    return out
