"""Benchmark: why the session's estimate of the decoder's sensitivity runs high.

Run by hand (not a test)::

    python bench/bench_rate_bias.py               # 20 runs per cell
    python bench/bench_rate_bias.py --runs 5
    python bench/bench_rate_bias.py --no-pooled-prior   # every pair starts at 0.5

The oracle learner (hard decisions of a decoder with known sensitivity = specificity, told
the truth and re-estimating it in the session, the learner's default) on trajectories 1–3.
Per run, against the decoder's true rate: the session's estimate at the end (MAP-EM), the
alarm rate of every decoding of the error pairs *with their true labels* (no estimation at
all: what the decodings the learner chose to collect say), and the same over each pair's
first decoding only (whether a pair is decoded once does not depend on its decodings; later
decodings are chosen from the earlier ones). Specificity likewise on the correct pairs.
Means over runs of (figure − true rate).
"""

from __future__ import annotations

import argparse

import numpy as np
from joblib import Parallel, delayed

from agent.decoder_belief import DecoderBelief
from agent.demonstrations import load_trajectory
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import GridWorld
from agent.online import OnlineIRL, run_online

CELLS = ((1, 0.7), (2, 0.7), (3, 0.7), (3, 0.8), (3, 0.65))


def run(traj: int, rate: float, i: int, pooled_prior: bool = True) -> dict:
    world = GridWorld()
    demo = load_trajectory(traj, world)
    irl = OnlineIRL(world, [demo], belief=DecoderBelief.symmetric(rate),
                    rng=np.random.default_rng(i), pooled_prior=pooled_prior)  # fmt: skip
    src = TrajectoryErrPModel(world, [demo], accuracy=rate, rng=np.random.default_rng(10**6 + i))
    res = run_online(irl, src, world)
    table = src.error_table
    mem = irl.memory
    out: dict = {"ok": res.converged, "em_sens": res.belief.sensitivity,
                 "em_spec": res.belief.specificity}  # fmt: skip
    for cls, name in ((True, "sens"), (False, "spec")):
        every, first, last_dropped = [], [], []
        for (s, a), ps in mem.pair_decodings().items():
            if bool(table[s, a]) != cls:
                continue
            hits = [(p >= mem.belief.threshold) == cls for p in ps]
            every += hits
            first.append(hits[0])
            last_dropped += hits[:-1]
        out[f"all_{name}"] = float(np.mean(every)) if every else np.nan
        out[f"first_{name}"] = float(np.mean(first)) if first else np.nan
        out[f"n_{name}"] = len(every)
        out[f"pairs_{name}"] = len(first)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--seed", type=int, default=7000)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument(
        "--no-pooled-prior", action="store_true", help="every pair's posterior starts at 0.5"
    )
    args = p.parse_args(argv)
    print(
        "| trajectory | rate | converged | EM sens − true | all error decodings − true | "
        "first decodings − true | EM spec − true | all correct decodings − true | first − "
        "true | decodings per error pair / correct pair |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for traj, rate in CELLS:
        rows = Parallel(n_jobs=args.jobs)(
            delayed(run)(traj, rate, args.seed + i, not args.no_pooled_prior)
            for i in range(args.runs)
        )

        def m(key: str, rows: list = rows, rate: float = rate) -> float:
            return float(np.nanmean([r[key] for r in rows])) - rate

        per_err = np.sum([r["n_sens"] for r in rows]) / np.sum([r["pairs_sens"] for r in rows])
        per_cor = np.sum([r["n_spec"] for r in rows]) / np.sum([r["pairs_spec"] for r in rows])
        print(
            f"| {traj} | {rate:g} | {sum(r['ok'] for r in rows)}/{len(rows)} | "
            f"{m('em_sens'):+.3f} | {m('all_sens'):+.3f} | {m('first_sens'):+.3f} | "
            f"{m('em_spec'):+.3f} | {m('all_spec'):+.3f} | {m('first_spec'):+.3f} | "
            f"{per_err:.1f} / {per_cor:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
