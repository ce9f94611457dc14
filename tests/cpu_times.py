"""Per-test CPU seconds: what makes the suite slow (``docs/benchmarks.md``, "The test suite").

``python -m pytest -p cpu_times`` lists, at the end, the tests that used the most CPU:
the test's process and the child processes that ended within it (the commands a test or a
fault row runs, their background sources), setup and teardown included; also under
pytest-xdist. ``--cpu-times N`` lists N tests (default 30), ``--cpu-times-out FILE`` writes
every test's figures as JSON lines. On a busy machine ``--durations`` mostly measures waiting
for a core; CPU seconds do not.
"""

from __future__ import annotations

import json
import resource
import time

import pytest

_KEY = "cpu_times"


def _cpu() -> tuple[float, float]:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("cpu_times")
    group.addoption("--cpu-times", type=int, default=30, metavar="N", help="tests to list")
    group.addoption("--cpu-times-out", default=None, metavar="FILE", help="JSON lines, all")


#: Each finished test's figures (in the controller, under pytest-xdist).
_SEEN: list[dict] = []
_START = pytest.StashKey[tuple[float, float, float]]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem):
    item.stash[_START] = (time.monotonic(), *_cpu())
    yield


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> None:
    if call.when == "teardown" and _START in item.stash:
        wall0, own0, kids0 = item.stash[_START]
        own, kids = _cpu()
        figures = {"wall": time.monotonic() - wall0, "own": own - own0, "children": kids - kids0}
        item.user_properties.append((_KEY, figures))


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.when != "teardown":
        return
    for key, figures in report.user_properties:
        if key == _KEY:
            _SEEN.append({"test": report.nodeid, **figures})


def pytest_terminal_summary(terminalreporter, exitstatus, config: pytest.Config) -> None:
    if not _SEEN:
        return
    rows = sorted(_SEEN, key=lambda r: -(r["own"] + r["children"]))
    out = config.getoption("--cpu-times-out")
    if out:
        with open(out, "w", encoding="utf-8") as f:
            f.writelines(json.dumps(r) + "\n" for r in rows)
    total = sum(r["own"] + r["children"] for r in rows)
    tr = terminalreporter
    tr.write_sep("=", f"CPU seconds per test ({len(rows)} tests, {total:.0f} CPU-s in all)")
    tr.write_line("   CPU    own  child   wall  test")
    for r in rows[: config.getoption("--cpu-times")]:
        cpu = r["own"] + r["children"]
        tr.write_line(
            f"{cpu:6.1f} {r['own']:6.1f} {r['children']:6.1f} {r['wall']:6.1f}  {r['test']}"
        )
