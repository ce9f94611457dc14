"""``errp-irl export-bids``: write a finished session recording into a BIDS dataset."""

from __future__ import annotations

import argparse

HELP = "export a session recording (XDF...) to BIDS with mne-bids"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the command's options."""
    parser.add_argument("recording", help="session file (*.xdf from errp-irl record, ...)")
    parser.add_argument("--bids-root", required=True, help="root folder of the BIDS dataset")
    parser.add_argument("--subject", required=True, help="BIDS subject label (e.g. 01)")
    parser.add_argument("--session", default=None, help="BIDS session label")
    parser.add_argument("--task", default="errp", help="BIDS task label (default errp)")
    parser.add_argument("--run", type=int, default=None, help="BIDS run number")
    parser.add_argument("--eeg-stream", default=None, help="XDF: EEG stream name")
    parser.add_argument("--line-freq", type=float, default=50.0, help="mains Hz (default 50)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing files")
    parser.add_argument(
        "--allow-truncated",
        action="store_true",
        help="export what is readable of a truncated or damaged XDF",
    )
    parser.add_argument(
        "--config", default=None, help="session TOML: [bids] name and authors of the dataset"
    )


def run(args: argparse.Namespace) -> int | dict:
    """Export and print the written path."""
    from app.config import load_config
    from app.recording.bids_export import export_bids

    bids = load_config(args.config).bids

    path = export_bids(
        args.recording,
        args.bids_root,
        args.subject,
        session=args.session,
        task=args.task,
        run=args.run,
        eeg_stream=args.eeg_stream,
        allow_truncated=args.allow_truncated,
        line_freq=args.line_freq,
        overwrite=args.overwrite,
        dataset_name=bids.name,
        authors=bids.authors,
    )
    print(f"wrote {path.fpath}")
    return {"bids_file": str(path.fpath)}
