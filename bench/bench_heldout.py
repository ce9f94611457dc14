"""Cross-validated vs held-out AUC on the real P300 recordings: ours against two peers.

Run by hand (not a test)::

    python bench/bench_heldout.py            # the held-out table (calibrate on some files,
                                             # evaluate on others), ours and the peers
    python bench/bench_heldout.py --next     # the "usable" promise: file k -> file k + 1
    python bench/bench_heldout.py --next --window 2   # files k, k + 1 -> file k + 2
    python bench/bench_heldout.py --null 'subject1-session1[0:2]' --rotations 20
                                             # false "usable" on label-rotated recordings
    python bench/bench_heldout.py --synthetic 8   # the same table on synthetic ErrP subjects

Peers run on exactly the epochs our chain cuts for the calibration and held-out files (the
model's filter, reference and window), with the same cross-validation folds:

- xDAWN(4) covariances + tangent space + logistic regression (pyRiemann, defaults);
- shrinkage LDA (scikit-learn, ``lsqr`` + Ledoit-Wolf) on 50 ms bin means, 0.2-0.6 s.
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2] / "shared" / "data" / "eeg-notebooks-p300"

#: (name, calibration files, held-out files) relative to ROOT; ``[a:b]`` slices a folder.
SPLITS = (
    ("s1 files 1-3 -> 4-6", "subject1-session1[0:3]", "subject1-session1[3:6]"),
    ("s1 files 4-6 -> 1-3", "subject1-session1[3:6]", "subject1-session1[0:3]"),
    ("s2 ses1 files 1-3 -> 4-5", "subject2/session1[0:3]", "subject2/session1[3:5]"),
    ("s2 ses2 files 1-2 -> 3", "subject2/session2[0:2]", "subject2/session2[2:3]"),
)

#: Across sessions of subject 2, whose P300 difference wave changes sign between sessions
#: (docs/decoder.md): no cross-validation inside one session can predict that, so these are
#: reported apart from the CV -> held-out drop.
CROSS_SESSION = (
    ("s2 session 1 -> 2", "subject2/session1", "subject2/session2"),
    ("s2 session 2 -> 1", "subject2/session2", "subject2/session1"),
)


def files(spec: str) -> list[Path]:
    """Files of ``folder`` or ``folder[a:b]`` under :data:`ROOT`, in time order."""
    folder, _, part = spec.partition("[")
    found = sorted((ROOT / folder).glob("*.csv"))
    if part:
        a, b = (int(v) for v in part.rstrip("]").split(":"))
        found = found[a:b]
    return found


def bin_means(X: np.ndarray, times: np.ndarray, start=0.2, stop=0.6, width=0.05) -> np.ndarray:
    """Mean of each channel in consecutive ``width`` bins from ``start`` to ``stop``."""
    edges = np.arange(start, stop + 1e-9, width)
    cols = []
    for a, b in itertools.pairwise(edges):
        sel = (times >= a) & (times < b)
        cols.append(X[:, :, sel].mean(axis=2))
    return np.stack(cols, axis=2).reshape(len(X), -1)


def peers() -> dict:
    """The two peer pipelines, fresh, each taking ``(X, times)``."""
    from pyriemann.estimation import XdawnCovariances
    from pyriemann.tangentspace import TangentSpace
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline

    return {
        "xDAWN(4)+TS+LR": lambda: make_pipeline(
            XdawnCovariances(nfilter=4, estimator="lwf", xdawn_estimator="lwf"),
            TangentSpace(metric="riemann"),
            LogisticRegression(max_iter=1000),
        ),
        "sLDA 50 ms bins 0.2-0.6 s": lambda: LinearDiscriminantAnalysis(
            solver="lsqr", shrinkage="auto"
        ),
    }


def _features(name: str, X: np.ndarray, times: np.ndarray) -> np.ndarray:
    return bin_means(X, times) if name.startswith("sLDA") else X


def peer_scores(es_tr, es_te) -> dict:
    """CV AUC (same folds as calibration) and held-out AUC of each peer."""
    from decoder.metrics import auc_delong
    from decoder.selection import make_folds

    out = {}
    for name, make in peers().items():
        Xtr, Xte = _features(name, es_tr.X, es_tr.times), _features(name, es_te.X, es_te.times)
        fold = make_folds(es_tr.groups, es_tr.samples, es_tr.y).of(es_tr.groups, es_tr.samples)
        p = np.full(len(es_tr.y), np.nan)
        for f in np.unique(fold):
            tr, te = fold != f, fold == f
            p[te] = make().fit(Xtr[tr], es_tr.y[tr]).predict_proba(Xtr[te])[:, 1]
        ok = np.isfinite(p)
        cv = auc_delong(es_tr.y[ok], p[ok])[0]
        held = auc_delong(es_te.y, make().fit(Xtr, es_tr.y).predict_proba(Xte)[:, 1])[0]
        out[name] = (cv, held)
    return out


def heldout_table(splits=SPLITS, **calibrate_kwargs) -> list[dict]:
    """One row per split: ours (CV, held-out, status) and the peers (CV, held-out)."""
    from decoder.calibration import calibrate, evaluate, read_all
    from decoder.dataset import extract_epochs

    rows = []
    for label, cal, held in splits:
        train, test = read_all(files(cal)), read_all(files(held))
        t0 = time.perf_counter()
        model, rep = calibrate(train, "2", "1", **calibrate_kwargs)
        seconds = time.perf_counter() - t0
        res = evaluate(model, test)
        chain = (model.filter, model.epochs, "2", "1", model.ch_names)
        es_tr, es_te = extract_epochs(train, *chain), extract_epochs(test, *chain)
        row = {
            "split": label,
            "ours": (rep["auc"], res["auc"]),
            "chose": rep["classifier"],
            "status": rep["status"],
            "p": rep["p_value"],
            "ba_lo": rep["balanced_accuracy_lo95"],
            "selection_cv": rep["selection_cv_auc"],
            "candidates": {c["classifier"]: round(c["cv_auc"], 3) for c in rep["candidates"]},
            "seconds": seconds,
            **peer_scores(es_tr, es_te),
        }
        rows.append(row)
        print(row, flush=True)
    return rows


def synthetic_table(n_subjects: int, **calibrate_kwargs) -> list[dict]:
    """The held-out table on synthetic ErrP subjects shaped like a feedback-ErrP study.

    Each subject has its own ErrP size (SNR 0.5-0.9), latencies (negativity 0.20-0.30 s,
    positivity 0.32-0.45 s) and jitter; seven 2-minute recordings of 32 channels at 200 Hz,
    30 % errors: calibrate on the first four with ``--tmax 0.6`` (epochs 0-0.6 s, like the
    review's -0.1...0.6 s epochs), evaluate on the other three.
    """
    from app.synth.signal import simulate_calibration_raw
    from decoder.calibration import calibrate, evaluate
    from decoder.dataset import extract_epochs
    from decoder.epochs import EpochSettings

    rows = []
    for s in range(n_subjects):
        rng = np.random.default_rng(100 + s)
        params = {
            "snr": float(rng.uniform(0.5, 0.9)),
            "errp_neg_latency": float(rng.uniform(0.2, 0.3)),
            "errp_pos_latency": float(rng.uniform(0.32, 0.45)),
            "errp_latency_jitter": float(rng.uniform(0.02, 0.05)),
        }
        raws = [
            simulate_calibration_raw(120, rng, n_channels=32, sfreq=200.0, error_rate=0.3, **params)
            for _ in range(7)
        ]
        train, test = raws[:4], raws[4:]
        t0 = time.process_time()
        model, rep = calibrate(train, "error", "correct", epoch_settings=EpochSettings(tmax=0.6),
                               **calibrate_kwargs)  # fmt: skip
        seconds = time.process_time() - t0
        res = evaluate(model, test)
        chain = (model.filter, model.epochs, "error", "correct", model.ch_names)
        es_tr, es_te = extract_epochs(train, *chain), extract_epochs(test, *chain)
        row = {
            "split": f"synth {s} (SNR {params['snr']:.2f})",
            "ours": (rep["auc"], res["auc"]),
            "chose": rep["classifier"],
            "status": rep["status"],
            "cpu_seconds": seconds,
            **peer_scores(es_tr, es_te),
        }
        rows.append(row)
        print(row, flush=True)
    return rows


def print_table(rows: list[dict]) -> None:
    """Markdown table: mean CV and held-out AUC per decoder, and the drop."""
    names = ["ours", *list(peers())]
    print("| | " + " | ".join(r["split"] for r in rows) + " | mean CV | mean held-out | drop |")
    print("|---" * (len(rows) + 4) + "|")
    for n in names:
        cv = np.array([r[n][0] for r in rows])
        held = np.array([r[n][1] for r in rows])
        cells = [f"{c:.3f} / {h:.3f}" for c, h in zip(cv, held, strict=True)]
        print(f"| {n} | " + " | ".join(cells) + f" | {cv.mean():.3f} | {held.mean():.3f} | "
              f"{cv.mean() - held.mean():+.3f} |")  # fmt: skip
    print("ours chose: " + ", ".join(f"{r['chose']} ({r['status']})" for r in rows))


def next_file_pairs(window: int = 1) -> list[tuple[str, str, str]]:
    """Every ``window`` consecutive files -> the next file within a folder; with ``window``
    1 also subject 2's session 1 -> session 2."""
    out = []
    for folder in ("subject1-session1", "subject2/session1", "subject2/session2"):
        n = len(files(folder))
        for k in range(n - window):
            name = f"{k + 1}" if window == 1 else f"{k + 1}-{k + window}"
            out.append((f"{folder} {name}->{k + window + 1}", f"{folder}[{k}:{k + window}]",
                        f"{folder}[{k + window}:{k + window + 1}]"))  # fmt: skip
    if window == 1:  # the one real next session: subject 2's second, its response changed
        out.append(("subject2 session 1->2", "subject2/session1", "subject2/session2"))
    return out


def promise_study(window: int = 1, pairs=None, **calibrate_kwargs) -> dict:
    """How often a "usable" calibration keeps AUC >= 0.65 on the next file (of ``pairs``,
    default :func:`next_file_pairs`)."""
    from decoder.calibration import calibrate, evaluate, read_all

    kept, usable, rows = 0, 0, []
    for label, cal, held in next_file_pairs(window) if pairs is None else pairs:
        model, rep = calibrate(read_all(files(cal)), "2", "1", **calibrate_kwargs)
        auc = evaluate(model, read_all(files(held)))["auc"]
        rows.append((label, rep["status"], rep["auc"], auc))
        print(f"  {label}: {rep['status']} (CV {rep['auc']:.3f}), next {auc:.3f}", flush=True)
        if rep["usable"]:
            usable += 1
            kept += auc >= 0.65
    print(f"usable {usable}/{len(rows)}; of them kept AUC >= 0.65: {kept}/{usable}")
    return {"usable": usable, "kept": kept, "rows": rows}


def rotated(raw, error_marker: str, correct_marker: str, rng: np.random.Generator):
    """A copy of ``raw`` whose error/correct labels are rotated along its markers."""
    from decoder.dataset import marker_matches
    from decoder.significance import rotate_labels

    out = raw.copy()
    desc = np.array(out.annotations.description, dtype=object)
    idx = np.flatnonzero([marker_matches(str(d), error_marker) or
                          marker_matches(str(d), correct_marker) for d in desc])  # fmt: skip
    order = idx[np.argsort(out.annotations.onset[idx], kind="stable")]
    y = np.array([marker_matches(str(d), error_marker) for d in desc[order]], dtype=int)
    y_rot = rotate_labels(y, np.zeros(len(y), int), rng)
    desc[order] = np.where(y_rot == 1, error_marker, correct_marker)
    out.set_annotations(
        type(out.annotations)(out.annotations.onset, out.annotations.duration, list(desc),
                              orig_time=out.annotations.orig_time)
    )  # fmt: skip
    return out


def null_usable(spec: str, n: int, seed: int = 0, **calibrate_kwargs) -> dict:
    """How often ``calibrate`` (defaults) calls label-rotated recordings usable (or weak)."""
    from decoder.calibration import calibrate, read_all

    raws = read_all(files(spec))
    rng = np.random.default_rng(seed)
    verdicts = []
    for i in range(n):
        null = [rotated(r, "2", "1", rng) for r in raws]
        _, rep = calibrate(null, "2", "1", **calibrate_kwargs)
        verdicts.append(rep["status"])
        print(f"  rotation {i}: {rep['status']} (AUC {rep['auc']:.3f}, p {rep['p_value']:.3f})",
              flush=True)  # fmt: skip
    out = {s: verdicts.count(s) for s in ("usable", "weak", "unusable")}
    print(f"{spec}: {out} of {n} label-rotated calibrations", flush=True)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--next", action="store_true", help="file k -> k + 1 promise study")
    parser.add_argument("--window", type=int, default=1,
                        help="--next: calibrate on this many consecutive files")  # fmt: skip
    parser.add_argument("--cross-session", action="store_true", help="subject 2 across sessions")
    parser.add_argument("--permutations", type=int, default=None)
    parser.add_argument("--null", metavar="FILES", help="null study on FILES (e.g. "
                        "'subject1-session1[0:2]')")  # fmt: skip
    parser.add_argument("--rotations", type=int, default=20, help="null study: data sets")
    parser.add_argument("--synthetic", type=int, metavar="N",
                        help="the held-out table on N synthetic ErrP subjects")  # fmt: skip
    args = parser.parse_args(argv)
    kwargs = {} if args.permutations is None else {"n_permutations": args.permutations}
    if args.next:
        promise_study(args.window, **kwargs)
        return
    if args.null:
        null_usable(args.null, args.rotations, **kwargs)
        return
    if args.synthetic:
        print_table(synthetic_table(args.synthetic, **kwargs))
        return
    print_table(heldout_table(CROSS_SESSION if args.cross_session else SPLITS, **kwargs))


if __name__ == "__main__":
    main()
