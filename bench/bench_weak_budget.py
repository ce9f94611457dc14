"""Benchmark: where the watched moves of a weak decoder go (the oracle learner at 60 % on the
21-move hook, ``bench_weak_decoders.py``'s hardest cell, its seeds 5000–5019).

Run by hand (not a test)::

    python bench/bench_weak_budget.py            # 20 runs, one line each

Per run: succeeded, stop reason, watched moves, decodings of demonstrated pairs and of the
others, the session's estimate of the decoder at the end (told the true 0.6/0.6), the five
most-decoded demonstrated pairs' decodings, iterations, the rate probes shown
(``agent.rate_probes``; ``--rate-probes`` runs the learner with them), the decodings
of true errors and their alarm rate (the data the sensitivity estimate rests on), and a last
line with the runs that succeeded and the mean watched moves.

``--fixed-rates SENS/SPEC``: the learner is told these rates and does not re-estimate them
(how much the cell depends on the sensitivity the learner believes; the decoder stays at
0.6/0.6; the pooled label prior is still estimated). ``--no-pooled-prior``: every pair's
posterior starts at 0.5 (``OnlineIRL(pooled_prior=False)``). The estimate printed per run
ends with the demonstrated pairs' pooled share of errors.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from agent.decoder_belief import DecoderBelief, parse_belief
from agent.demonstrations import load_trajectory
from agent.errors import AgentInputError
from agent.errp_models import TrajectoryErrPModel
from agent.gridworld import GridWorld
from agent.online import OnlineIRL, run_online


def _rates(text: str) -> DecoderBelief:
    try:
        return parse_belief(text)
    except AgentInputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--seed", type=int, default=5000)
    p.add_argument("--rate-probes", action="store_true")
    p.add_argument("--fixed-rates", type=_rates, default=None, metavar="SENS/SPEC")
    p.add_argument("--no-pooled-prior", action="store_true")
    args = p.parse_args(argv)
    succeeded, watched = 0, []
    world = GridWorld()
    demo = load_trajectory("h21", world, Path(__file__).with_name("data") / "long_paths.toml")
    pairs = set(demo.pairs)
    for i in range(args.seed, args.seed + args.runs):
        belief = args.fixed_rates or DecoderBelief.symmetric(0.6)
        irl = OnlineIRL(
            world,
            [demo],
            belief=belief,
            rng=np.random.default_rng(i),
            rate_probes=args.rate_probes,
            pooled_prior=not args.no_pooled_prior,
        )
        irl.memory.estimate_accuracy = args.fixed_rates is None
        src = TrajectoryErrPModel(world, [demo], accuracy=0.6, rng=np.random.default_rng(10**6 + i))
        res = run_online(irl, src, world)
        ok = res.converged and res.final_path == list(demo.pairs)
        dec = irl.memory.pair_decodings()
        on = sum(len(v) for k, v in dec.items() if k in pairs)
        off = sum(len(v) for k, v in dec.items() if k not in pairs)
        top = sorted((len(dec.get(q, [])) for q in demo.pairs), reverse=True)[:5]
        # The decodings of true errors: what the sensitivity estimate has to go on.
        err = [p >= 0.5 for k, v in dec.items() if src.is_error(*k) for p in v]
        b = res.belief
        shares = irl.memory.shares
        share = f", demonstrated share {shares[0]:.3f}" if shares else ""
        succeeded += ok
        watched.append(res.watched_moves)
        print(
            f"{i} {'ok' if ok else 'FAILED'} {res.stop_reason} watched {res.watched_moves}: "
            f"demonstrated {on}, others {off}; estimate {b.sensitivity:.3f}/{b.specificity:.3f}"
            f"{share}; "
            f"most-decoded pairs {top}; iterations {res.iterations}; probes {irl.probes}; "
            f"true errors decoded {len(err)}, their alarm rate {np.mean(err):.3f}"
        )
    print(f"succeeded {succeeded}/{args.runs}, watched mean {np.mean(watched):.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
