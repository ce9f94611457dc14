"""Print the fault table (markdown) for a source tree: ``python tests/faults/table.py``.

``--tree PATH`` runs every case against another checkout (e.g. a clone of ``main``, for a
before/after comparison); ``-k TEXT`` keeps the cases whose id contains TEXT; ``--fast`` skips
the slow ones. One case at a time (the machine is shared).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from cases import CASES
from harness import TREE, run_fault


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tree", type=Path, default=TREE, help="checkout to test")
    parser.add_argument(
        "-k", default="", help="only cases whose id contains this (several: comma-separated)"
    )
    parser.add_argument("--fast", action="store_true", help="skip slow cases")
    args = parser.parse_args(argv)
    sys.path.insert(1, str(TREE))
    from app import lsl_config

    lsl_config.apply()  # as tests/conftest.py: TTL-0 multicast, not liblsl's machine scope
    wanted = args.k.split(",")
    cases = [c for c in CASES if any(w in c.id for w in wanted) and not (args.fast and c.slow)]
    print("| case | fault | expected | outcome | exit | s | cpu s |")
    print("|---|---|---|---|---|---|---|")
    bad = 0
    for case in cases:
        cpu0 = _cpu()
        with tempfile.TemporaryDirectory() as tmp:
            try:
                out = run_fault(case, Path(tmp), args.tree)
            except Exception as exc:  # the harness's own setup failed: say so, go on
                bad += 1
                print(f"| {case.id} | {case.what} | {case.exit} | setup failed: {exc} | | | |")
                continue
        bad += not out.ok
        cell = out.verdict().replace("|", "\\|")
        rc = "hang" if out.hung else out.returncode
        print(
            f"| {case.id} | {case.what} | {case.exit} | {cell} | {rc} | {out.seconds:.1f} "
            f"| {_cpu() - cpu0:.1f} |",
            flush=True,
        )
    print(f"\n{len(cases) - bad} of {len(cases)} cases as they should be", flush=True)
    return 0


def _cpu() -> float:
    """User + system CPU seconds of this process and its waited-for children so far."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


if __name__ == "__main__":
    sys.exit(main())
