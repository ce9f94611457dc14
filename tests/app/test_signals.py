"""The signal policy in-process: SIGINT/SIGTERM raise Interrupted, deferred sections hold
them, a Qt event loop hears them. (Whole commands under signals: tests/faults.)"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from app import signals
from app.outputs import staged


def _kill_soon(sig: int, delay: float = 0.1) -> threading.Timer:
    timer = threading.Timer(delay, os.kill, (os.getpid(), sig))
    timer.start()
    return timer


@pytest.mark.parametrize(
    ("sig", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)]
)
def test_a_signal_raises_interrupted_with_its_exit_status(sig: int, status: int) -> None:
    with signals.policy("test", grace=None), pytest.raises(signals.Interrupted) as exc:
        _kill_soon(sig)
        time.sleep(5)
    assert exc.value.exit_status == status and exc.value.name == signal.Signals(sig).name
    assert isinstance(exc.value, KeyboardInterrupt)


def test_policy_restores_the_previous_handlers() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with signals.policy("test", grace=None):
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_deferred_section_runs_its_callback_and_raises_after() -> None:
    heard: list[int] = []
    done = []
    with (
        signals.policy("test", grace=None),
        pytest.raises(signals.Interrupted),
        signals.deferred(heard.append),
    ):
        _kill_soon(signal.SIGTERM).join()
        time.sleep(0.05)  # the handler runs here, between bytecodes: no exception
        done.append(True)
    assert heard == [signal.SIGTERM] and done == [True]


def test_staged_files_appear_together_or_not_at_all(tmp_path) -> None:
    model, js = tmp_path / "m.skops", tmp_path / "m.skops.json"
    model.write_text("old model")
    with pytest.raises(KeyboardInterrupt), staged(model, js) as (tmp_model, tmp_json):
        tmp_model.write_text("new model")
        raise KeyboardInterrupt  # before the JSON is written
    assert model.read_text() == "old model" and not js.exists()
    with staged(model, js) as (tmp_model, tmp_json):
        tmp_model.write_text("new model")
        tmp_json.write_text("{}")
    assert model.read_text() == "new model" and js.read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.skops", "m.skops.json"]


@pytest.mark.gui
def test_ctrl_c_reaches_an_idle_qt_event_loop() -> None:
    from PySide6 import QtCore

    from app.gui.window import ensure_app

    # A QApplication, as the product makes: a bare QCoreApplication left in this process
    # would abort the first Qt Quick window a later test in the same worker opens.
    app = ensure_app()
    loop = QtCore.QEventLoop()
    guard = QtCore.QTimer()
    guard.setSingleShot(True)
    guard.timeout.connect(loop.quit)  # the test never hangs
    with (
        signals.policy("test", grace=None),
        pytest.raises(signals.Interrupted),
        signals.deferred(lambda signum: loop.quit()),
        signals.qt_wakeup(),
    ):
        guard.start(5000)
        _kill_soon(signal.SIGINT, 0.2)
        t0 = time.monotonic()
        loop.exec()
        elapsed = time.monotonic() - t0
    assert elapsed < 1.0 and guard.isActive()
    guard.stop()
    assert app is not None


def test_a_sighup_ignored_by_nohup_stays_ignored() -> None:
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with signals.policy("test", grace=None):
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(0.1)  # nothing raised
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)


_ESSENTIAL_CHILD = """
import os, signal, sys, time
from pathlib import Path
from app import signals

done = Path(sys.argv[1])
with signals.policy("child", grace=0.2), signals.deferred():
    os.kill(os.getpid(), signal.SIGTERM)  # the watchdog starts: forced exit in 0.2 s
    if sys.argv[2] == "essential":
        with signals.essential():
            time.sleep(1.0)  # longer than the grace: a summary written on a slow machine
            done.write_text("written")
    elif sys.argv[2] == "stuck":
        with signals.essential():
            time.sleep(10)  # longer than the grace and the essential grace together
            done.write_text("written")
    else:
        time.sleep(1.0)
        done.write_text("written")
    time.sleep(10)  # ...and the watchdog ends the process, its grace long over
"""


@pytest.mark.parametrize("kind", ["essential", "plain", "stuck"])
def test_the_forced_exit_waits_for_an_essential_section(tmp_path, kind: str) -> None:
    import subprocess
    import sys

    done = tmp_path / "done"
    proc = subprocess.run(
        [sys.executable, "-c", _ESSENTIAL_CHILD, str(done), kind],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 143
    last = proc.stderr.strip().splitlines()[-1]
    what = "what it must finish (a summary.json)" if kind == "stuck" else "its clean-up"
    assert last.startswith(f"child: stopped by SIGTERM, forced exit: {what} had not ended"), last
    assert done.exists() == (kind == "essential")


_LAST_WORD_CHILD = """
import os, signal, sys, time
from app import signals

try:
    with signals.policy("child", grace=0.2), signals.deferred():
        os.kill(os.getpid(), signal.SIGTERM)  # the watchdog starts
        with signals.essential():
            time.sleep(0.6)  # a summary written on a slow machine, past the grace
except signals.Interrupted as exc:  # what app.cli does once the command unwound
    time.sleep(0.05)
    print(f"child: stopped by {exc.name}", file=sys.stderr)
    signals.end_process(exc.exit_status)
"""


def test_a_stop_that_wrote_its_essential_part_late_says_stopped_by() -> None:
    """The watchdog, once the essential section ended past the grace, does not cut in
    before the command's own line (it said "did not stop within 0.2 s" then)."""
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", _LAST_WORD_CHILD], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 143
    assert proc.stderr.strip().splitlines() == ["child: stopped by SIGTERM"], proc.stderr


def test_end_process_flushes_and_skips_the_teardown(tmp_path) -> None:
    import subprocess
    import sys

    child = (
        "import atexit, sys\n"
        "from app import signals\n"
        "atexit.register(lambda: print('teardown ran', file=sys.stderr))\n"
        "sys.stdout.write('last line')\n"  # buffered, not yet written
        "signals.end_process(130)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", child], capture_output=True, text=True, timeout=30
    )
    assert proc.returncode == 130 and proc.stdout == "last line"
    assert "teardown ran" not in proc.stderr
