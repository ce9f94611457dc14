"""The online AUC over a session whose decoder learns in it (co-adaptation).

Run by hand (not a test), on the run folders of a closed-loop sweep::

    errp-irl simulate --task closed-loop --calibration-moves 0 --snr 1 --runs 20 --seed 100 \\
        --trajectory 3 --jobs 1 --out runs/cal0-t3
    python bench/plot_coadaptation.py runs/cal0-t3/snr-1/run-* --out docs/coadaptation.png

The online moves of each run (``online_log.jsonl``) are cut into windows of ``--window``
moves in the order they were shown. Per window: the share of moves decoded (the rest are
undecodable — ``untrained`` before the first fit of a session without calibration), and
the AUC of the decoded P(error) against the synthetic subject's truth (the trajectory ErrP
model of the run's trajectory: a move off the demonstration, or backwards along it, is an
error), pooled over the runs still going in that window, and the mean of each run's own AUC
in the window (runs with 3 or more moves of each class there; pooling mixes the score scales
of different runs' decoders). Printed as a Markdown table; the mean per-run AUC drawn with
``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np


def _moves(folder: Path) -> list[tuple[int, int, float | None]]:
    """``(state, action, p_error)`` of every online move, in the order shown."""
    shown: dict[int, tuple[int, int]] = {}
    decided: dict[int, float | None] = {}
    for line in (folder / "online_log.jsonl").read_text(encoding="utf-8").splitlines():
        e = json.loads(line)
        if e["event"] == "move":
            shown[e["move"]] = (e["state"], e["action"])
        elif e["event"] == "decision":
            decided[e["move"]] = e["p_error"]
    return [(*shown[m], decided.get(m)) for m in sorted(shown)]


def _auc(y: np.ndarray, p: np.ndarray) -> float | None:
    from decoder.metrics import auc_delong

    if y.sum() < 3 or (~y).sum() < 3:
        return None
    return auc_delong(y, p)[0]


def windows(folders: list[Path], width: int) -> list[dict]:
    """Per window of ``width`` moves: runs, moves, decoded share, pooled AUC."""
    from app.synth.person import trajectory_error_model

    runs = []
    for folder in folders:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        table = trajectory_error_model(s["trajectory"]).error_table
        runs.append([(bool(table[st, a]), p) for st, a, p in _moves(folder)])
    rows = []
    for k in range(max(len(r) for r in runs) // width + 1):
        part = [m for r in runs for m in r[k * width : (k + 1) * width]]
        if not part:
            break
        n_runs = sum(len(r) > k * width for r in runs)
        dec = [(t, p) for t, p in part if p is not None]
        y = np.array([t for t, _ in dec], dtype=bool)
        p = np.array([v for _, v in dec], dtype=float)
        per_run = []
        for r in runs:
            mine = [(t, v) for t, v in r[k * width : (k + 1) * width] if v is not None]
            a = _auc(np.array([t for t, _ in mine], bool), np.array([v for _, v in mine]))
            if a is not None:
                per_run.append(a)
        rows.append(
            {
                "moves": f"{k * width + 1}–{(k + 1) * width}",
                "runs": n_runs,
                "decoded": len(dec) / len(part),
                "auc": _auc(y, p) if dec else None,
                "auc_per_run": float(np.mean(per_run)) if per_run else None,
                "runs_scored": len(per_run),
            }
        )
    return rows


#: Fewest runs scored in a window for it to be drawn (later windows hold few, hard runs).
MIN_RUNS_DRAWN = 5
#: Bins of session epochs for the refits' out-of-fold AUC.
EPOCH_BINS = (0, 60, 90, 120, 160, 400)


def refit_curve(folders: list[Path]) -> list[dict]:
    """Adopted refits binned by the session epochs they were fitted on: the AUC they were
    adopted with (a first fit: over every kept epoch, out of fold where it learnt from it; a
    later refit: over the held-back epochs), against the demonstration's labels, which are
    the synthetic subject's truth."""
    fits = []
    for folder in folders:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        fits += [(r["epochs"], r["candidate_auc"]) for r in s["decoder_refits"] if r["adopted"]]
    rows = []
    for lo, hi in itertools.pairwise(EPOCH_BINS):
        inside = [a for n, a in fits if lo < n <= hi]
        if inside:
            rows.append(
                {"epochs": f"{lo + 1}–{hi}", "mid": (lo + hi) / 2, "fits": len(inside),
                 "auc": float(np.mean(inside))}
            )  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    """Print the table of the given run folders; draw it with ``--out``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders holding online_log.jsonl")
    p.add_argument("--window", type=int, default=40, help="moves per window (40)")
    p.add_argument(
        "--label", action="append", default=None, help="with --group: one label per group"
    )
    p.add_argument(
        "--group",
        action="append",
        type=int,
        default=None,
        help="run folders per group, in order (several curves in one figure)",
    )
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    sizes = args.group or [len(args.runs)]
    labels = args.label or ["runs"] * len(sizes)
    if sum(sizes) != len(args.runs) or len(labels) != len(sizes):
        raise SystemExit("--group sizes must add up to the run folders, one --label each")
    groups, curves, start = [], [], 0
    for size, label in zip(sizes, labels, strict=True):
        part = args.runs[start : start + size]
        groups.append((label, windows(part, args.window)))
        curves.append((label, refit_curve(part)))
        start += size
    for label, rows in groups:
        print(
            f"\n{label}\n\n| moves | runs | decoded | online AUC (pooled) | mean per-run AUC "
            "(runs) |\n|---|---:|---:|---:|---:|"
        )
        for r in rows:
            auc = "–" if r["auc"] is None else f"{r['auc']:.3f}"
            each = "–" if r["auc_per_run"] is None else f"{r['auc_per_run']:.3f}"
            print(
                f"| {r['moves']} | {r['runs']} | {r['decoded']:.0%} | {auc} | {each} "
                f"({r['runs_scored']}) |"
            )
    for label, rows in curves:
        if rows:
            print(f"\n{label}: adopted refits\n\n| session epochs | fits | AUC adopted with |")
            print("|---|---:|---:|")
            for r in rows:
                print(f"| {r['epochs']} | {r['fits']} | {r['auc']:.3f} |")
    if args.out is None:
        return 0
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for k, (label, rows) in enumerate(groups):
        done = [
            (i, r["auc_per_run"])
            for i, r in enumerate(rows)
            if r["auc_per_run"] is not None and r["runs_scored"] >= MIN_RUNS_DRAWN
        ]
        x = [(i + 0.5) * args.window for i, _ in done]
        y = [a for _, a in done]
        ax.plot(x, y, "o-", color=f"C{k}", label=label)
    for k, (label, rows) in enumerate(curves):
        if rows:
            mids, aucs = [r["mid"] for r in rows], [r["auc"] for r in rows]
            ax2.plot(mids, aucs, "o-", color=f"C{k}", label=label)
    ax.set_xlabel(f"online moves shown (windows of {args.window}; ≥ {MIN_RUNS_DRAWN} runs)")
    ax.set_ylabel("online AUC of the decoded moves (mean over runs)")
    ax2.set_xlabel("session epochs a refit was fitted on")
    ax2.set_ylabel("adopted refit: the AUC it was adopted with (mean)")
    for a in (ax, ax2):
        a.axhline(0.5, color="grey", lw=1, ls=":")
        a.set_ylim(0.45, 1.0)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
