"""``errp-irl evaluate``: apply a calibrated model to other recordings."""

from __future__ import annotations

import argparse

HELP = "apply a calibrated ErrP model to recordings and score it (writes --out JSON)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the arguments."""
    parser.add_argument("model", metavar="MODEL", help="model file from errp-irl calibrate")
    parser.add_argument("files", nargs="+", metavar="FILE", help="recordings to evaluate")
    parser.add_argument("--out", required=True, metavar="JSON", help="results file to write")
    from app.commands.calibrate import add_reading_arguments

    add_reading_arguments(parser)
    parser.add_argument(
        "--adapt", type=int, metavar="N",
        help="adapt to these recordings first, unsupervised, on their first N epochs "
        "(re-centring and a threshold that follows P(error))",
    )  # fmt: skip
    parser.add_argument(
        "--online",
        choices=("auto", "truth", "scripted", "rule"),
        help="score the decisions an online session recorded, labels from (app.analysis.scoring)",
    )
    parser.add_argument("--trajectory", type=int, default=1, help="--online rule's trajectory")


def run(args: argparse.Namespace) -> int | dict:
    """Evaluate and write the JSON results."""
    from pathlib import Path

    from app.errors import UserError

    if args.adapt is not None and args.adapt < 1:
        raise UserError("--adapt needs a number of epochs, e.g. --adapt 100")
    from app.outputs import staged
    from decoder.calibration import evaluate, read_all
    from decoder.jsonio import write_json
    from decoder.persistence import load_model

    model = load_model(args.model)
    if args.online:
        return _report_online(args, float(model.threshold))
    raws = read_all(
        args.files,
        eeg_stream=args.eeg_stream,
        marker_stream=args.marker_stream,
        allow_truncated=args.allow_truncated,
    )
    result = evaluate(
        model, raws, names=[Path(f).name for f in args.files], adapt_epochs=args.adapt
    )
    result["model"] = str(args.model)
    with staged(args.out) as (tmp,):
        write_json(result, tmp)
    lo, hi = result["auc_ci95"]
    print(
        f"{result['epochs']['error']} error and {result['epochs']['correct']} correct epochs "
        f"(rejected {result['rejected']['error']} + {result['rejected']['correct']}): AUC "
        f"{result['auc']:.3f} [95% CI {lo:.3f}, {hi:.3f}], balanced accuracy "
        f"{result['balanced_accuracy']:.3f}, sensitivity {result['sensitivity']:.3f}, "
        f"specificity {result['specificity']:.3f}; status {result['status']} "
        f"(permutation p = {result['p_value']:.3f})"
    )
    print(f"wrote {args.out}")
    if "warning" in result:
        print(f"warning: {result['warning']}")
    return result


def _report_online(args: argparse.Namespace, threshold: float) -> dict:
    """``--online LABELS``: score the decisions a session recorded, print, write."""
    from pathlib import Path

    from app.analysis.scoring import score_online
    from app.errors import UserError
    from decoder.jsonio import write_json

    if len(args.files) != 1:
        raise UserError("--online scores one session recording at a time")
    result = score_online(
        args.files[0], threshold=threshold, labels=args.online, trajectory=args.trajectory
    )
    write_json(result, Path(args.out))
    line = (
        f"{result['moves']} moves, {result['decided']} decided, {result['scored']} scored "
        f"({result['errors']} errors, labels: {result['labels']})"
    )
    if "auc" in result:
        lo, hi = result["auc_ci95"]
        line += (
            f": AUC {result['auc']:.3f} [95% CI {lo:.3f}, {hi:.3f}], balanced accuracy "
            f"{result['balanced_accuracy']:.3f} at threshold {threshold:.3f}"
        )
    else:
        line += f": {result['warning']}"
    print(line)
    print(f"wrote {args.out}")
    return result
