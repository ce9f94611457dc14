"""Calibration report figure: ERPs per class and difference, ROC curve, confusion matrix."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def roc_points(y: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """False- and true-positive rates of every threshold (from the highest score down)."""
    order = np.argsort(-p, kind="stable")
    ys = np.asarray(y, dtype=bool)[order]
    tpr = np.concatenate([[0.0], np.cumsum(ys) / max(1, ys.sum())])
    fpr = np.concatenate([[0.0], np.cumsum(~ys) / max(1, (~ys).sum())])
    return fpr, tpr


def best_channel(X: np.ndarray, y: np.ndarray) -> int:
    """Index of the channel with the largest error-minus-correct difference (RMS over time)."""
    diff = X[y == 1].mean(axis=0) - X[y == 0].mean(axis=0)
    return int(np.argmax(np.sqrt((diff**2).mean(axis=1))))


def draw_report(report: dict, title: str = "ErrP calibration"):
    """The calibration report as a matplotlib figure (ERP, ROC, confusion matrix).

    Parameters
    ----------
    report : dict
        As returned by :func:`decoder.calibration.calibrate` (uses its ``"_erp"`` entry: the
        ERP epochs with their pre-stimulus ``"baseline"``, and the cross-validated ``"p"``).
    title : str
        Figure title.

    Returns
    -------
    fig : matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    erp = report["_erp"]
    X, y, times, picks = erp["X"], erp["y"], erp["times"] * 1e3, erp["picks"]
    p, ok, y_cv = erp["p"], erp["ok"], erp.get("y_cv", y)
    baseline = erp.get("baseline")
    ch = best_channel(X, y)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), layout="constrained")
    ax = axes[0]
    for cls, label, color in ((1, "error", "tab:red"), (0, "correct", "tab:blue")):
        sel = X[y == cls, ch]
        mean = sel.mean(axis=0)
        sem = sel.std(axis=0, ddof=1) / np.sqrt(len(sel))
        used = report.get("epochs", {}).get(label, {}).get("used", len(sel))
        of = f" of {used} used" if used != len(sel) else ""
        ax.plot(times, mean, color=color, label=f"{label} (n={len(sel)}{of})")
        ax.fill_between(times, mean - sem, mean + sem, color=color, alpha=0.2)
    ax.plot(times, X[y == 1, ch].mean(0) - X[y == 0, ch].mean(0), "k", lw=2, label="difference")
    ax.axhline(0, color="0.6", lw=0.8)
    if baseline is not None:
        b0, b1 = baseline[0] * 1e3, baseline[1] * 1e3
        ax.axvspan(b0, b1, color="0.9", zorder=0)
        ylabel = f"µV (baseline {b0:.0f}…{b1:.0f} ms)"
    else:
        ylabel = "µV (no pre-stimulus baseline)"
    ax.set(xlabel="time after marker (ms)", ylabel=ylabel, title=f"Grand average at {picks[ch]}")
    ax.legend(fontsize=8)

    fpr, tpr = roc_points(y_cv[ok], p[ok])
    lo, hi = report["auc_ci95"]
    ax = axes[1]
    ax.plot(fpr, tpr, "tab:purple", lw=2)
    ax.plot([0, 1], [0, 1], "--", color="0.6")
    ax.set(
        xlabel="1 − specificity",
        ylabel="sensitivity",
        title=f"ROC (cross-validated): AUC {report['auc']:.3f} [{lo:.3f}, {hi:.3f}]",
        aspect="equal",
    )

    ax = axes[2]
    cm = np.asarray(report["confusion"])
    ax.imshow(cm, cmap="Blues")
    for (i, j), v in np.ndenumerate(cm):
        color = "white" if v > cm.max() / 2 else "black"
        ax.text(j, i, str(v), ha="center", va="center", color=color, fontsize=14)
    ax.set(
        xticks=[0, 1],
        yticks=[0, 1],
        xticklabels=["called correct", "called error"],
        yticklabels=["true correct", "true error"],
        title=(f"threshold {report['threshold']:.2f}: bal. acc. {report['balanced_accuracy']:.2f}"),
    )
    status = {"usable": "usable", "weak": "WEAK"}.get(report["status"], "NOT USABLE (chance level)")
    fig.suptitle(f"{title} — {report['classifier']}, {status}")
    return fig


def write_report(report: dict, path: str | Path, title: str = "ErrP calibration") -> Path:
    """Draw the calibration report (:func:`draw_report`) to a PNG file.

    Parameters
    ----------
    report : dict
        As returned by :func:`decoder.calibration.calibrate`.
    path : str or Path
        Output PNG.
    title : str
        Figure title.

    Returns
    -------
    path : Path
    """
    import matplotlib.pyplot as plt

    fig = draw_report(report, title)
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
