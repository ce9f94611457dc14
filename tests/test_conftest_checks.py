"""The suite's own guards (tests/conftest.py) catch what they are meant to catch."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).with_name("conftest.py").read_text()


@pytest.mark.lsl
def test_a_test_that_leaves_an_lsl_outlet_open_fails(pytester: pytest.Pytester) -> None:
    pytester.makeconftest(CONFTEST)
    pytester.makepyfile(
        test_leak="""
        import uuid

        import pylsl

        KEPT = []


        def test_leaks():
            name = f"leak-{uuid.uuid4().hex[:8]}"
            info = pylsl.StreamInfo(name, "EEG", 1, 100.0, "float32", name)
            KEPT.append(pylsl.StreamOutlet(info))


        def test_closes():
            name = f"closed-{uuid.uuid4().hex[:8]}"
            outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "EEG", 1, 100.0, "float32", name))
            del outlet
        """
    )
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, errors=1)
    result.stdout.fnmatch_lines(["*the test left 1 LSL outlet(s) open: leak-*"])
