"""``errp-irl simulate --task closed-loop``: flags and run (a part of the simulate command).

The simulation itself is :mod:`app.session.closed_loop`; this module only reads the flags,
checks them (one line per mistake) and prints the per-SNR table.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from app.config import SessionConfig
from app.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags only ``--task closed-loop`` reads (defaults: :data:`app.config.SYNTHETIC`)."""
    from app.commands.shared import add_recorded_subject_arguments, add_synthetic_arguments

    group = parser.add_argument_group("--task closed-loop")
    add_synthetic_arguments(group, several_snrs=True)
    group.add_argument(
        "--calibration-errors",
        type=int,
        default=None,
        help="scripted wrong moves of the calibration block (25; at most half its moves)",
    )
    group.add_argument(
        "--evidence",
        choices=("decisions", "scores"),
        default=None,
        help="what a decoding is to the agent: its score or its hard decision (irl.evidence; "
        "default scores)",
    )
    group.add_argument(
        "--coadapt",
        action="store_true",
        default=None,
        help="the decoder learns in the session from settled labels (decoder.coadapt; always "
        "on with --calibration-moves 0)",
    )
    add_recorded_subject_arguments(group)
    group.add_argument(
        "--permutations",
        type=int,
        default=None,
        metavar="N",
        help="label rotations of the block calibration's significance test (default: as "
        "`errp-irl calibrate`; 0 skips it: a sweep's convergence and AUC do not read it)",
    )


@dataclass(frozen=True)
class Sweep:
    """What ``--task closed-loop`` runs: every run's session config (before its seed is
    added), the SNRs, the runs per SNR and the cap size."""

    config: SessionConfig
    snrs: tuple[float, ...]
    runs: int
    channels: int


def sweep(args: argparse.Namespace) -> Sweep:
    """The sweep the flags ask for (unset flags: the synthetic and IRL defaults)."""
    from agent.experiment import ExperimentConfig
    from app.commands.shared import irl_settings
    from app.config import SYNTHETIC, override, synthetic_defaults

    snrs = tuple(args.snr or [SYNTHETIC.snr])
    channels = SYNTHETIC.channels if args.channels is None else args.channels
    runs = ExperimentConfig.runs if args.runs is None else args.runs
    if any(not s >= 0 for s in snrs):
        raise UserError(f"--snr must be >= 0, got {list(snrs)}")
    if not 16 <= channels <= 64:
        raise UserError(f"--channels must be between 16 and 64, got {channels}")
    if runs < 1:
        raise UserError(f"--runs {runs} must be at least 1")
    if args.permutations is not None and args.permutations < 0:
        raise UserError(f"--permutations must be 0 or more, got {args.permutations}")
    config = override(
        synthetic_defaults(SessionConfig()),
        seed=args.seed,
        task_trajectory=args.trajectory,
        task_calibration_moves=args.calibration_moves,
        task_calibration_errors=args.calibration_errors,
        task_trajectories_file=args.trajectories,
        decoder_permutations=args.permutations,
        irl_evidence=args.evidence,
        decoder_coadapt=args.coadapt,
    )
    config = replace(config, irl=replace(config.irl, **vars(irl_settings(args))))
    return Sweep(config, snrs, runs, channels)


def run_command(args: argparse.Namespace) -> int:
    """``errp-irl simulate --task closed-loop``: the sweep, its summary and table."""
    from app.commands.simulate import worker_count
    from app.session.folder import SessionFolder

    plan = sweep(args)
    if not args.subject_recordings and (
        args.error_marker is not None or args.correct_marker is not None
    ):
        raise UserError("--error-marker and --correct-marker go with --subject-recordings FILE...")
    out = SessionFolder(args.out, overwrite=args.overwrite, kind="simulation").create()
    if args.subject_recordings:
        return _run_recorded(args, plan, out)
    # The session and the decoder (MNE, scikit-learn) load only once every flag passed.
    from app.session.closed_loop import markdown_table, run_sweep

    with _dask_client(args.backend):
        summary = run_sweep(
            plan.config,
            snrs=list(plan.snrs),
            runs=plan.runs,
            n_channels=plan.channels,
            out=out,
            jobs=worker_count(args.jobs, len(plan.snrs) * plan.runs, args.backend),
            backend=args.backend,
        )
    print(markdown_table(summary), end="")
    print(
        f"{len(summary['runs'])} closed-loop runs in {summary['wall_seconds']:.1f} s wall; "
        f"wrote {out / 'summary.json'}"
    )
    return 0


def _run_recorded(args: argparse.Namespace, plan: Sweep, out: Path) -> int:
    """``--subject-recordings``: closed-loop runs on the recorded subject; one line per run."""
    import json

    import numpy as np

    from app.session.closed_loop import simulate_run
    from app.synth.recorded import RecordedSubject
    from decoder.calibration import read_all

    if args.error_marker is None or args.correct_marker is None:
        raise UserError(
            "--subject-recordings needs --error-marker M and --correct-marker M (the two "
            "classes' marker texts in the recordings)"
        )
    raws = read_all(args.subject_recordings)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for run in range(plan.runs):
        cfg = replace(plan.config, seed=plan.config.seed + run)
        subject = RecordedSubject(
            raws, args.error_marker, args.correct_marker, np.random.default_rng(cfg.seed),
            trajectory=cfg.task.trajectory, trajectories_file=cfg.task.trajectories_file,
        )  # fmt: skip
        s = simulate_run(cfg, snr=0.0, person=subject, out=out / f"run{run}")
        rows.append(s)
        cv = (s.get("calibration") or {}).get("cv_auc")
        auc = s.get("online_auc")
        print(
            f"run {run}: calibration CV AUC {'-' if cv is None else f'{cv:.3f}'}, online-pool "
            f"AUC {'-' if auc is None else f'{auc:.3f}'}, converged {s.get('irl_converged')}, "
            f"watched moves {s.get('moves')} ({s.get('ending')})"
        )
    (out / "summary.json").write_text(json.dumps({"runs": rows}, indent=2, default=str))
    print(f"{len(rows)} closed-loop runs on the recorded subject; wrote {out / 'summary.json'}")
    return 0


@contextlib.contextmanager
def _dask_client(backend: str) -> Iterator[None]:
    """``--backend dask``: connect to ``$DASK_SCHEDULER_ADDRESS`` (a running scheduler), or
    start a local cluster for the sweep when none is given."""
    if backend != "dask":
        yield
        return
    from distributed import Client

    address = os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    try:
        client = Client(address) if address else Client(processes=True)
    except OSError as exc:
        raise UserError(
            f"cannot reach the dask scheduler at {address}: {exc} (check "
            "DASK_SCHEDULER_ADDRESS, e.g. tcp://host:8786)"
        ) from None
    with client:
        yield
