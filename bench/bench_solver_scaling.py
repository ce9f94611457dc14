"""Benchmark: cost of one IRL iteration's inner solve versus the number of states.

Open square worlds of side 10, 50 and 200 (10², 50², 200² states), start in one corner and
goal in the other; the reward of every solve is an IRL-like one, R = w · φ for unit-norm
random weights over the report's feature construction (one-hot x, one-hot y, actions), the
same for every solver of a size. Each solver solves it cold (a fresh solver, no warm start)
``--repeats`` times; the median CPU time of one solve (this process, one BLAS thread) is
reported — on a shared machine wall time mostly measures the neighbours. Solvers:

* ``value-iteration`` — tabular Q-value iteration (the default inner solver);
* ``qlearning`` — tabular Q-learning with its default caps (2000 episodes of ≤ 100 steps:
  its cost is bounded by the caps, not by the number of states);
* ``fitted-q`` and ``lspi`` — the linear approximations on the world's RBF basis
  (:mod:`agent.approx_solvers`);
* ``mlp-q`` — neural fitted value iteration (PyTorch; skipped without the ``deep`` extra),
  with a fixed budget of ``--mlp-sweeps`` sweeps so the largest world stays measurable;
* ``maxent-step`` — one MaxEnt IRL iteration's own work, as :class:`agent.maxent.MaxEntIRL`
  does it: hard policy iteration, soft policy iteration started from its soft-greedy policy
  (sparse LU evaluations with soft Bellman sweeps between them), and the discounted
  visitation from the last factorisation (:mod:`agent.policy_iteration`);
* ``soft-vi-step`` — the same step with soft value iteration in place of policy iteration
  (:func:`agent.maxent.soft_q`), for comparison.

The slope of log(time) against log(states) between the two largest sizes is printed per
solver (1 = linear) and the plot is written to ``--png``.

Run: ``OPENBLAS_NUM_THREADS=1 python bench/bench_solver_scaling.py [--png FILE]`` (default
``docs/solver-scaling.png``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

SIZES = (10, 50, 200)


def _problem(size: int, gamma: float):
    from agent.basis_features import make_features
    from agent.gridworld import GridWorld
    from agent.planning import PlanningProblem

    world = GridWorld(width=size, height=size, x_min=0, y_min=0, start=(0, 0),
                      goal=(size - 1, size - 1))
    fmap = make_features("report", world, use_errp=False)
    w = np.random.default_rng(size).normal(size=fmap.n_features)
    w /= np.linalg.norm(w)
    return PlanningProblem(world=world, base_reward=fmap.base_reward(w), gamma=gamma)


def _solvers(mlp_sweeps: int) -> dict:
    from agent.approx_solvers import LinearFittedQSolver, LSPISolver
    from agent.qlearning import QLearningSolver
    from agent.value_iteration import ValueIterationSolver

    out = {
        "value-iteration": lambda: ValueIterationSolver(max_sweeps=100000),
        "qlearning": QLearningSolver,
        "fitted-q": LinearFittedQSolver,
        "lspi": LSPISolver,
    }
    try:
        from agent.neural_solver import MLPQSolver
    except Exception:
        print("mlp-q skipped: PyTorch (the deep extra) is not installed")
    else:
        out["mlp-q"] = lambda: MLPQSolver(sweeps=mlp_sweeps, tol=0.0)
    return out


def _maxent_step(problem) -> None:
    from agent.maxent import MaxEntIRL, _softmax
    from agent.policy_iteration import hard_policy_iteration, soft_policy_iteration

    w, r = problem.world, problem.base_reward
    hq, _, _ = hard_policy_iteration(r, w.next_state, problem.gamma)
    tol = MaxEntIRL.__init__.__kwdefaults__["soft_tol"]  # MaxEntIRL's own default
    sol = soft_policy_iteration(r, w.next_state, problem.gamma, tol, probs0=_softmax(hq))
    sol.visitation(w.start_state)


def _soft_vi_step(problem) -> None:
    from agent.maxent import soft_q, visitation

    w = problem.world
    q, v, _ = soft_q(problem.base_reward, w.next_state, problem.gamma, 1e-4)
    visitation(np.exp(q - v[:, None]), w.next_state, w.start_state, problem.gamma)


STEPS = {"maxent-step": _maxent_step, "soft-vi-step": _soft_vi_step}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gamma", type=float, default=0.95)
    parser.add_argument("--mlp-sweeps", type=int, default=20)
    parser.add_argument("--png", default="docs/solver-scaling.png")
    parser.add_argument("--json", default=None, help="also write the figures here")
    args = parser.parse_args(argv)

    solvers = _solvers(args.mlp_sweeps)
    names = [*solvers, *STEPS]
    times: dict[str, list[float]] = {n: [] for n in names}
    states = [s * s for s in args.sizes]
    for size in args.sizes:
        problem = _problem(size, args.gamma)
        for name in names:
            runs = []
            for rep in range(args.repeats):
                rng = np.random.default_rng(rep)
                t0 = time.process_time()
                if name in STEPS:
                    STEPS[name](problem)
                else:
                    solvers[name]().solve(problem, rng)
                runs.append(time.process_time() - t0)
            times[name].append(float(np.median(runs)))
            print(f"{size:>4}x{size:<4} {name:<16} {times[name][-1] * 1e3:10.1f} ms", flush=True)
    print("\nslope of log(time) vs log(states) between the two largest sizes (1 = linear):")
    slopes = {}
    for name in names:
        t = times[name]
        slopes[name] = math.log(t[-1] / t[-2]) / math.log(states[-1] / states[-2])
        print(f"  {name:<16} {slopes[name]:.2f}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for name in names:
        ax.plot(states, times[name], marker="o", label=f"{name} (slope {slopes[name]:.2f})")
    ref = np.array(states, dtype=float)
    ax.plot(ref, times["value-iteration"][0] * ref / ref[0], "k:", lw=0.8, label="linear")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("states")
    ax.set_ylabel("one inner solve, median CPU time (s)")
    ax.set_title(f"Cost per IRL iteration vs world size (γ = {args.gamma})")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(args.png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png)
    print(f"wrote {args.png}")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"states": states, "seconds": times, "slopes": slopes}, indent=2) + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
