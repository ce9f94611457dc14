"""``errp-irl calibrate``: train an ErrP decoder from recordings and write the model file."""

from __future__ import annotations

import argparse

HELP = "calibrate an ErrP decoder from recordings (writes MODEL, MODEL.json and MODEL.png)"


def _optional_float(text: str) -> float | None:
    if text.lower() in ("none", "off"):
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'none', got {text!r}") from None


def add_chain_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the causal chain and the epochs."""
    g = parser.add_argument_group("preprocessing and epochs")
    g.add_argument("--l-freq", type=_optional_float, default=0.1, help="high-pass Hz (0.1)")
    g.add_argument("--h-freq", type=_optional_float, default=25.0, help="low-pass Hz (25)")
    g.add_argument("--notch", type=_optional_float, default=None, help="line frequency Hz")
    g.add_argument("--no-car", action="store_true", help="skip the common average reference")
    g.add_argument("--tmin", type=float, default=0.0, help="epoch start after marker, s (0)")
    g.add_argument("--tmax", type=float, default=0.8, help="epoch end after marker, s (0.8)")
    g.add_argument(
        "--baseline", type=float, nargs=2, metavar=("START", "END"), help="baseline window, s"
    )
    g.add_argument("--picks", help="comma-separated channels (default: fronto-central)")
    g.add_argument(
        "--reject",
        type=_optional_float,
        default=150.0,
        help="peak-to-peak rejection threshold in µV, or 'none' (150)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the arguments."""
    parser.add_argument("files", nargs="+", metavar="FILE", help="recordings (.xdf .csv .fif ...)")
    parser.add_argument("--error-marker", required=True, help="marker of error moves, e.g. 2")
    parser.add_argument("--correct-marker", required=True, help="marker of correct moves")
    parser.add_argument("--out", required=True, metavar="MODEL", help="model file to write")
    parser.add_argument("--eeg-stream", help="XDF: name of the EEG stream")
    add_chain_arguments(parser)
    g = parser.add_argument_group("classifier")
    g.add_argument(
        "--classifier", choices=("auto", "all", "lda", "xdawn2_ts", "xdawn4_ts"),
        default="auto",
        help="pipeline; auto picks xDAWN 2 or 4 filters by cross-validation, all adds LDA",
    )  # fmt: skip
    g.add_argument(
        "--choose-band", action="store_true",
        help="also cross-validate the band 1-12 Hz against --l-freq/--h-freq",
    )  # fmt: skip
    g.add_argument(
        "--target-specificity", type=float,
        help="threshold for this specificity (default: best balanced accuracy)",
    )  # fmt: skip


def chain_settings(args: argparse.Namespace):
    """FilterSettings and EpochSettings from parsed arguments."""
    from decoder.epochs import EpochSettings
    from decoder.preprocessing import FilterSettings

    picks = tuple(p.strip() for p in args.picks.split(",") if p.strip()) if args.picks else None
    fs = FilterSettings(l_freq=args.l_freq, h_freq=args.h_freq, notch=args.notch,
                        car=not args.no_car)  # fmt: skip
    es = EpochSettings(
        tmin=args.tmin,
        tmax=args.tmax,
        baseline=tuple(args.baseline) if args.baseline else None,
        picks=picks,
        reject_uv=args.reject,
    )
    return fs, es


def run(args: argparse.Namespace) -> int | dict:
    """Calibrate, write the model, its JSON summary and the report figure."""
    from pathlib import Path

    from app.errors import UserError
    from app.outputs import staged
    from decoder.calibration import AUTO_BANDS, calibrate_files
    from decoder.jsonio import write_json
    from decoder.persistence import save_model
    from decoder.report import write_report

    if args.target_specificity is not None and not 0 < args.target_specificity < 1:
        raise UserError("--target-specificity must be between 0 and 1, e.g. 0.9")
    fs, es = chain_settings(args)
    bands = None
    if args.choose_band:
        bands = [(fs.l_freq, fs.h_freq), *[b for b in AUTO_BANDS if b != (fs.l_freq, fs.h_freq)]]
    import logging

    logging.getLogger(__name__).info(
        "reading %d recording(s), then cross-validating the candidate pipelines "
        "(a line per candidate)",
        len(args.files),
    )
    model, report = calibrate_files(
        args.files,
        args.error_marker,
        args.correct_marker,
        filter_settings=fs,
        epoch_settings=es,
        classifier=args.classifier,
        bands=bands,
        target_specificity=args.target_specificity,
        eeg_stream=args.eeg_stream,
    )
    out = Path(args.out)
    png = out.with_name(out.name + ".png")
    # The model, its JSON and its figure appear together or not at all (Ctrl-C, full disk).
    with staged(out, png, out.with_name(out.name + ".json")) as (tmp_model, tmp_png, tmp_json):
        save_model(model, tmp_model)
        write_report(report, tmp_png, title=out.name)
        summary = {k: v for k, v in report.items() if not k.startswith("_")}
        summary["model"] = str(out)
        summary["report"] = str(png)
        write_json(summary, tmp_json)
    n = report["epochs"]
    lo, hi = report["auc_ci95"]
    print(
        f"epochs used: {n['error']['used']} error, {n['correct']['used']} correct; rejected "
        f"(amplitude): {n['error']['rejected']} error, {n['correct']['rejected']} correct"
    )
    print(
        f"{report['classifier']} {report['filter']['l_freq']}-{report['filter']['h_freq']} Hz, "
        f"{report['cv']} CV: AUC {report['auc']:.3f} [95% CI {lo:.3f}, {hi:.3f}], "
        f"balanced accuracy {report['balanced_accuracy']:.3f}, sensitivity "
        f"{report['sensitivity']:.3f}, specificity {report['specificity']:.3f} "
        f"at threshold {report['threshold']:.3f}"
    )
    print(f"wrote {out}, {out.name}.json, {png.name}")
    if not report["usable"]:
        print(f"warning: {report['warning']}")
    return summary
