"""``errp-irl evaluate``: apply a calibrated model to other recordings."""

from __future__ import annotations

import argparse

HELP = "apply a calibrated ErrP model to recordings and score it (writes --out JSON)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the arguments."""
    parser.add_argument("model", metavar="MODEL", help="model file from errp-irl calibrate")
    parser.add_argument("files", nargs="+", metavar="FILE", help="recordings to evaluate")
    parser.add_argument("--out", required=True, metavar="JSON", help="results file to write")
    parser.add_argument("--eeg-stream", help="XDF: name of the EEG stream")
    parser.add_argument(
        "--online",
        choices=("auto", "truth", "scripted", "rule"),
        help="score the decisions an online session recorded, labels from (app.session.scoring)",
    )
    parser.add_argument("--trajectory", type=int, default=1, help="--online rule's trajectory")


def run(args: argparse.Namespace) -> int | dict:
    """Evaluate and write the JSON results."""
    from pathlib import Path

    from app.outputs import staged
    from decoder.calibration import evaluate, read_all
    from decoder.jsonio import write_json
    from decoder.persistence import load_model

    model = load_model(args.model)
    if args.online:
        from app.session.scoring import report_online

        return report_online(args, float(model.threshold))
    raws = read_all(args.files, args.eeg_stream)
    result = evaluate(model, raws, names=[Path(f).name for f in args.files])
    result["model"] = str(args.model)
    with staged(args.out) as (tmp,):
        write_json(result, tmp)
    lo, hi = result["auc_ci95"]
    print(
        f"{result['epochs']['error']} error and {result['epochs']['correct']} correct epochs "
        f"(rejected {result['rejected']['error']} + {result['rejected']['correct']}): AUC "
        f"{result['auc']:.3f} [95% CI {lo:.3f}, {hi:.3f}], balanced accuracy "
        f"{result['balanced_accuracy']:.3f}, sensitivity {result['sensitivity']:.3f}, "
        f"specificity {result['specificity']:.3f}"
    )
    print(f"wrote {args.out}")
    return result
