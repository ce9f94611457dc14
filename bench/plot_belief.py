"""Plot the decoder belief of closed-loop runs: told → estimated in the session → true.

Run by hand (not a test), on the run folders of a closed-loop sweep::

    errp-irl simulate --task closed-loop --trajectory 3 --snr 1 --runs 4 --seed 100 \\
        --permutations 0 --out runs/belief
    python bench/plot_belief.py runs/belief/snr-1/run-* --out docs/belief-trajectory.png

Per run: the session's estimate of sensitivity and specificity after every IRL iteration,
against the watched moves so far (``irl_belief_estimates`` of ``summary.json``); at 0 the
rates the agent was told (the calibration's out-of-fold operating point); dashed, the
decoder's true rates over the run's decoded online moves against the synthetic subject's
ground truth (``online_sensitivity``, ``online_specificity``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    """Draw the figure of the given run folders."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders holding summary.json")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = []
    for folder in args.runs:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        if s.get("irl_belief_estimates"):
            runs.append((folder.name, s))
    if not runs:
        raise SystemExit("no run folder with irl_belief_estimates (an online session) given")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (name, s) in enumerate(runs):
        c = colors[k % len(colors)]
        est = s["irl_belief_estimates"]
        watched = [0] + [e["watched"] for e in est]
        told = s["irl_belief_told"]
        for ax, key in zip(axes, ("sensitivity", "specificity"), strict=True):
            ax.plot(watched, [told[key]] + [e[key] for e in est], color=c, label=name)
            ax.plot([0], [told[key]], "o", color=c)
            true = s.get(f"online_{key}")
            if true is not None:
                ax.axhline(true, color=c, ls="--", lw=1)
    for ax, key in zip(axes, ("sensitivity", "specificity"), strict=True):
        ax.set_title(f"{key}: told (dot) → estimated (line) → true (dashed)")
        ax.set_xlabel("watched moves")
        ax.set_ylim(0.4, 1.0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("rate")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out} ({len(runs)} runs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
