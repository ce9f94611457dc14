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


def _notch(text: str) -> float | str | None:
    return "auto" if text.lower() == "auto" else _optional_float(text)


def add_reading_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the recording readers (shared by calibrate and evaluate)."""
    parser.add_argument("--eeg-stream", help="XDF: name of the EEG stream")
    parser.add_argument(
        "--marker-stream", help="XDF: name of the marker stream (default: streams typed Markers)"
    )
    parser.add_argument(
        "--allow-truncated", action="store_true",
        help="XDF: use what a truncated file holds instead of refusing it",
    )  # fmt: skip


def add_chain_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the causal chain and the epochs."""
    g = parser.add_argument_group("preprocessing and epochs")
    g.add_argument("--l-freq", type=_optional_float, default=0.1, help="high-pass Hz (0.1)")
    g.add_argument("--h-freq", type=_optional_float, default=25.0, help="low-pass Hz (25)")
    g.add_argument(
        "--notch", type=_notch, default="auto",
        help="mains notch Hz, 'auto' (50 or 60 Hz as the data show) or 'none' (auto)",
    )  # fmt: skip
    g.add_argument(
        "--reference", choices=("car", "none", "auto"), default="car",
        help="common average, the recording's own, or the better by cross-validation (car)",
    )  # fmt: skip
    g.add_argument("--no-car", action="store_true", help="same as --reference none")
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
    add_reading_arguments(parser)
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
    g.add_argument(
        "--permutations", type=int, default=None, metavar="N",
        help="label rotations of the significance test, each redoing the selection "
        "(20; 0 skips the test)",
    )  # fmt: skip


def chain_settings(args: argparse.Namespace):
    """FilterSettings and EpochSettings from parsed arguments."""
    from decoder.filter_settings import FilterSettings

    notch = args.notch if isinstance(args.notch, float) else None
    # Checked before decoder.epochs imports SciPy: a bad band or notch is refused at once.
    fs = FilterSettings(l_freq=args.l_freq, h_freq=args.h_freq, notch=notch,
                        car=not args.no_car)  # fmt: skip
    from decoder.epochs import EpochSettings

    picks = tuple(p.strip() for p in args.picks.split(",") if p.strip()) if args.picks else None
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

    if args.target_specificity is not None and not 0 < args.target_specificity < 1:
        raise UserError("--target-specificity must be between 0 and 1, e.g. 0.9")
    if args.permutations is not None and args.permutations < 0:
        raise UserError("--permutations must be 0 or more, e.g. 20")
    # Settings are checked before the decoder's libraries are imported and any file is read,
    # so a bad value costs nothing.
    fs, es = chain_settings(args)
    from app.outputs import staged
    from decoder.calibration import AUTO_BANDS, ERP_BASELINE, N_PERMUTATIONS, calibrate_files
    from decoder.jsonio import write_json
    from decoder.persistence import save_model
    from decoder.report import write_report

    n_perm = N_PERMUTATIONS if args.permutations is None else args.permutations
    reference = "none" if args.no_car else args.reference
    bands = None
    if args.choose_band:
        bands = [(fs.l_freq, fs.h_freq), *[b for b in AUTO_BANDS if b != (fs.l_freq, fs.h_freq)]]
    import logging

    logging.getLogger(__name__).info("calibrating on %d recording(s)…", len(args.files))
    model, report = calibrate_files(
        args.files,
        args.error_marker,
        args.correct_marker,
        filter_settings=fs,
        epoch_settings=es,
        classifier=args.classifier,
        bands=bands,
        target_specificity=args.target_specificity,
        reference=reference,
        notch=args.notch,
        n_permutations=n_perm,
        eeg_stream=args.eeg_stream,
        marker_stream=args.marker_stream,
        allow_truncated=args.allow_truncated,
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
    lost = {
        k: n["error"][k] + n["correct"][k]
        for k in ("gap", "non_finite", "warm_up", "flat_channel", "outside")
        if n["error"][k] + n["correct"][k]
    }
    other = "".join(f", {v} {k.replace('_', '-')}" for k, v in lost.items())
    print(
        f"epochs used: {n['error']['used']} error, {n['correct']['used']} correct; rejected "
        f"(amplitude): {n['error']['rejected']} error, {n['correct']['rejected']} correct{other}"
    )
    erp = report.get("erp_epochs")
    if erp and (erp["error"], erp["correct"]) != (n["error"]["used"], n["correct"]["used"]):
        print(
            f"figure: ERP of {erp['error']} error and {erp['correct']} correct of those epochs "
            f"(the others lack the {-1000 * ERP_BASELINE[0]:.0f} ms before their marker, its "
            "baseline: filter warm-up, recording start)"
        )
    if report["bad_channels"] or report["ignored_channels"]:
        print(
            f"channels: {len(report['channels'])} EEG used; bad (excluded): "
            f"{', '.join(report['bad_channels']) or 'none'}; not EEG (ignored): "
            f"{', '.join(report['ignored_channels']) or 'none'}"
        )
    print(
        f"{report['classifier']} {report['filter']['l_freq']}-{report['filter']['h_freq']} Hz, "
        f"{'nested ' if report.get('nested_cv') else ''}{report['cv']} CV: AUC "
        f"{report['auc']:.3f} [95% CI {lo:.3f}, {hi:.3f}], "
        f"balanced accuracy {report['balanced_accuracy']:.3f} "
        f"(95% lower bound {report['balanced_accuracy_lo95']:.3f}), sensitivity "
        f"{report['sensitivity']:.3f}, specificity {report['specificity']:.3f} "
        f"at threshold {report['threshold']:.3f}; {report['reference']} reference"
    )
    if n_perm > 0:
        print(f"status: {report['status']} (permutation p = {report['p_value']:.3f})")
    else:  # no rotations: the p the status rests on is the DeLong interval's, not a test's
        print(f"status: {report['status']} (no permutation test: {report['significance_test']})")
    print(f"wrote {out}, {out.parent / (out.name + '.json')}, {png}")
    if "eog_control" in report:
        eog = report["eog_control"]
        print(
            f"EOG control ({', '.join(eog['channels'])}): P(error) vs EOG amplitude Spearman r "
            f"{eog['spearman_r']:.2f}; EOG amplitude alone AUC {eog['eog_auc']:.2f}"
        )
    for name, why in report.get("eog_skipped", {}).items():
        print(f"EOG channel {name} not used as EOG: {why}")
    for key in ("warning", "eog_warning"):
        if key in report:
            print(f"warning: {report[key]}")
    return summary
