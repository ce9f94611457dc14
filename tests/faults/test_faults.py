"""The fault-injection suite: every row of :data:`faults.cases.CASES`, run as a user would.

Each case runs ``errp-irl`` in a child process with one fault injected and asserts: the
expected exit status, the one expected line on stderr, no traceback, no hang (stops within 2 s
of a signal), no orphaned child process, nothing lost (the case's own check). Cases with live
LSL streams or long runs are marked ``slow``.
"""

from __future__ import annotations

import pytest
from cases import CASES
from harness import SHARED_DATA, run_fault


def _param(case):
    marks = [pytest.mark.slow] if case.slow else []
    if case.lsl:
        marks.append(pytest.mark.lsl)
    if case.realdata:
        marks.append(
            pytest.mark.skipif(not SHARED_DATA.is_dir(), reason=f"no real data at {SHARED_DATA}")
        )
    return pytest.param(case, id=case.id, marks=marks)


@pytest.mark.parametrize("case", [_param(c) for c in CASES])
def test_fault(case, tmp_path):
    outcome = run_fault(case, tmp_path)
    assert outcome.ok, f"{case.id}: {outcome.verdict()}\n{outcome.stderr[-3000:]}"
