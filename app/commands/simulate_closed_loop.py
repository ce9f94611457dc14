"""``errp-irl simulate --task closed-loop``: flags and run (a part of the simulate command).

The simulation itself is :mod:`app.session.closed_loop`; this module only reads the flags,
checks them (one line per mistake) and prints the per-SNR table.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator

from app.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags only ``--task closed-loop`` reads."""
    group = parser.add_argument_group("--task closed-loop")
    group.add_argument(
        "--snr",
        type=float,
        action="append",
        default=None,
        help="synthetic subject's ErrP strength, repeatable (default 2)",
    )
    group.add_argument("--channels", type=int, default=32, help="synthetic cap size (16-64)")
    group.add_argument(
        "--calibration-moves", type=int, default=80, help="moves of the calibration block (80)"
    )
    group.add_argument(
        "--permutations",
        type=int,
        default=None,
        metavar="N",
        help="label rotations of the block calibration's significance test (default 20, as "
        "`errp-irl calibrate`; 0 skips it: a sweep's convergence and AUC do not read it)",
    )


def run_command(args: argparse.Namespace) -> int:
    """``errp-irl simulate --task closed-loop``: the sweep, its summary and table."""
    from app.commands.simulate import _register_backend, worker_count
    from app.config import SessionConfig, override
    from app.session.closed_loop import markdown_table, run_sweep

    snrs = args.snr or [2.0]
    if any(not s >= 0 for s in snrs):
        raise UserError(f"--snr must be >= 0, got {snrs}")
    if not 16 <= args.channels <= 64:
        raise UserError(f"--channels must be between 16 and 64, got {args.channels}")
    if args.runs < 1:
        raise UserError(f"--runs {args.runs} must be at least 1")
    if args.jobs == 0:
        raise UserError("--jobs 0 runs nothing: use -1 for all cores or a positive count")
    if args.permutations is not None and args.permutations < 0:
        raise UserError(f"--permutations must be 0 or more, got {args.permutations}")
    config = SessionConfig(seed=args.seed)
    # The demo's defaults: short pauses between rollouts, as `errp-irl demo` runs.
    config = override(
        config,
        task_trajectory=args.trajectory,
        task_calibration_moves=args.calibration_moves,
        task_trajectories_file=args.trajectories,
        pacing_iteration_pause=0.75,
        decoder_permutations=args.permutations,
    )
    from app.session.folder import SessionFolder

    _register_backend(args.backend)
    out = SessionFolder(args.out, overwrite=args.overwrite, kind="simulation").create()
    with _dask_client(args.backend):
        summary = run_sweep(
            config,
            snrs=snrs,
            runs=args.runs,
            n_channels=args.channels,
            out=out,
            jobs=worker_count(args.jobs, len(snrs) * args.runs, args.backend),
            backend=args.backend,
        )
    print(markdown_table(summary), end="")
    print(
        f"{len(summary['runs'])} closed-loop runs in {summary['wall_seconds']:.1f} s wall; "
        f"wrote {out / 'summary.json'}"
    )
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
