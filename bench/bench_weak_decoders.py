"""Benchmark: the online learner with weak decoders — long demonstrations, scores vs decisions.

Run by hand (not a test)::

    python bench/bench_weak_decoders.py                 # 20 runs per cell
    python bench/bench_weak_decoders.py --runs 5        # quicker look
    python bench/bench_weak_decoders.py --part scores   # only the scores-vs-decisions table
    python bench/bench_weak_decoders.py --part long --rate-probes   # the learner with its
                                                        # rate probes (agent.rate_probes)
    python bench/bench_weak_decoders.py --no-pooled-prior   # every pair starts at 0.5

Part ``long``: hard decisions of a 65 % decoder on the two serpentine demonstrations of
``bench/data/long_paths.toml`` (41 and 45 moves) and of a 60 % decoder on its 21-move hook;
the agent is told the true rates, the session re-estimates them and pools the label prior
(the learner's defaults). Bars: ≥ 19/20 succeeded at 65 %, ≥ 18/20 at 60 %, within the
default watched budget.

Part ``scores``: a decoder whose log-odds score is normal per class (unit variance, means
±d/2, so its AUC is Φ(d/√2)), on trajectory 3 and the 21-move hook at AUC 0.70 and 0.82.
The same decodings are used as hard decisions at the midpoint threshold (rates Φ(d/2)) or
as scores (the belief's score model), both told the truth and re-estimated in the session;
per cell succeeded and mean watched moves, and the ratio scores / decisions.
Seeds are fixed per (cell, run): both evidence kinds see the same decoder noise stream.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from statistics import NormalDist

import numpy as np
from joblib import Parallel, delayed

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import load_trajectory
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import GridWorld
from agent.online import OnlineIRL, run_online

LONG_PATHS = Path(__file__).with_name("data") / "long_paths.toml"
LONG_CELLS = (("s41", 0.65), ("s45", 0.65), ("h21", 0.60))
SCORE_CELLS = ((3, 0.70), ("h21", 0.70), (3, 0.82), ("h21", 0.82))


class ScoreDecoder:
    """Decoded P(error) = σ(score), score ~ N(±d/2, 1) by the move's true label."""

    def __init__(self, truth: TrajectoryErrPModel, d: float, rng: np.random.Generator):
        self.truth, self.d, self.rng = truth, d, rng

    def p_error(self, move) -> float:
        err = self.truth.is_error(move.state, move.action)
        s = self.rng.normal(self.d / 2 if err else -self.d / 2, 1.0)
        return 1.0 / (1.0 + math.exp(-s))


def _demo(traj, world):
    path = None if isinstance(traj, int) else LONG_PATHS
    return load_trajectory(traj, world, path)


def run_long(
    traj, accuracy: float, i: int, rate_probes: bool = False, pooled_prior: bool = True
) -> dict:
    world = GridWorld()
    demo = _demo(traj, world)
    irl = OnlineIRL(
        world,
        [demo],
        belief=DecoderBelief.symmetric(accuracy),
        rng=np.random.default_rng(i),
        rate_probes=rate_probes,
        pooled_prior=pooled_prior,
    )
    src = TrajectoryErrPModel(
        world, [demo], accuracy=accuracy, rng=np.random.default_rng(10**6 + i)
    )
    res = run_online(irl, src, world)
    ok = res.converged and res.final_path == list(demo.pairs)
    return {"ok": ok, "watched": res.watched_moves, "stop": res.stop_reason, "probes": irl.probes}


def run_scores(traj, auc: float, i: int, soft: bool, pooled_prior: bool = True) -> dict:
    world = GridWorld()
    demo = _demo(traj, world)
    d = math.sqrt(2.0) * NormalDist().inv_cdf(auc)
    rate = NormalDist().cdf(d / 2)
    belief = DecoderBelief(rate, rate, score_model=(d / 2, -d / 2, 1.0) if soft else None)
    irl = OnlineIRL(
        world, [demo], belief=belief, rng=np.random.default_rng(i), pooled_prior=pooled_prior
    )
    truth = TrajectoryErrPModel(world, [demo])
    src = ScoreDecoder(truth, d, np.random.default_rng(10**6 + i))
    res = run_online(irl, src, world)
    ok = res.converged and res.final_path == list(demo.pairs)
    return {"ok": ok, "watched": res.watched_moves, "stop": res.stop_reason}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (tables on stdout)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--seed", type=int, default=5000, help="first run's seed (held out)")
    p.add_argument("--part", choices=("all", "long", "scores"), default="all")
    p.add_argument(
        "--rate-probes", action="store_true", help="part long with the learner's rate probes"
    )
    p.add_argument(
        "--no-pooled-prior",
        action="store_true",
        help="every pair's posterior starts at the prior 0.5 (OnlineIRL(pooled_prior=False))",
    )
    args = p.parse_args(argv)
    pooled = not args.no_pooled_prior
    t0 = time.perf_counter()
    seeds = range(args.seed, args.seed + args.runs)
    par = Parallel(n_jobs=args.jobs)
    if args.part in ("all", "long"):
        print("| demonstration | decoder | succeeded | watched mean | p90 | probes mean | stops |")
        print("|---|---|---:|---:|---:|---:|---|")
        probes = args.rate_probes
        for traj, acc in LONG_CELLS:
            rows = par(delayed(run_long)(traj, acc, i, probes, pooled) for i in seeds)
            w = np.array([r["watched"] for r in rows])
            stops = sorted({r["stop"] for r in rows})
            print(
                f"| {traj} ({len(_demo(traj, GridWorld()).pairs) - 1} moves) | {acc:.0%} | "
                f"{sum(r['ok'] for r in rows)}/{len(rows)} | {w.mean():.0f} | "
                f"{np.percentile(w, 90):.0f} | {np.mean([r['probes'] for r in rows]):.0f} | "
                f"{', '.join(stops)} |",
                flush=True,
            )
    if args.part in ("all", "scores"):
        print()
        print("| demonstration | AUC | decisions: succeeded, watched mean | "
              "scores: succeeded, watched mean | scores / decisions |")  # fmt: skip
        print("|---|---:|---|---|---:|")
        for traj, auc in SCORE_CELLS:
            cell = {}
            for soft in (False, True):
                rows = par(delayed(run_scores)(traj, auc, i, soft, pooled) for i in seeds)
                cell[soft] = (sum(r["ok"] for r in rows), np.mean([r["watched"] for r in rows]))
            n = len(seeds)
            print(
                f"| {traj} | {auc:.2f} | {cell[False][0]}/{n}, {cell[False][1]:.0f} | "
                f"{cell[True][0]}/{n}, {cell[True][1]:.0f} | "
                f"{cell[True][1] / cell[False][1]:.2f} |",
                flush=True,
            )
    print(f"\n{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
