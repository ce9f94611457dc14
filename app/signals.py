"""One signal policy for every command: SIGINT, SIGTERM and SIGHUP stop it cleanly, within 2 s.

:func:`policy` (entered once by the command line) makes both signals raise
:class:`Interrupted` in the main thread, so every command's ``finally`` blocks run: recorders
write their stream footers, players and subjects close their outlets, sessions write their
summary. The exit status is ``128 + signum`` (130 for Ctrl-C, 143 for SIGTERM, 129 for
SIGHUP: the terminal closed), as a shell reports a signalled process. A SIGHUP the command
was started to ignore (``nohup``) stays ignored.

Four rules keep that promise:

* **Deferred sections** (:func:`deferred`): where raising at an arbitrary bytecode would do
  harm (a Qt event loop, where an exception in a slot is printed and then ignored; or writing a
  model file and its JSON, which belong together), a signal calls a callback instead (quit the
  loop, ask the session to stop) and :func:`raise_if_requested` raises it afterwards.
* **A watchdog**: a stop that takes longer than :data:`STOP_GRACE` seconds (a worker stuck in
  a system call) reaps the child processes and ends the process with the same status, its
  last line ``stopped by SIGTERM, forced exit: ...`` saying why. XDF
  files (:class:`~app.recording.xdf_writer.XdfWriter`) are readable at any instant, so a
  forced exit loses at most the last flush interval. What must not be cut short (a
  session's stop path up to its ``summary.json``) runs inside :func:`essential`: the
  watchdog waits for it, at most :data:`ESSENTIAL_GRACE` seconds more, and once it ended
  leaves the command :data:`LAST_WORD_GRACE` seconds to print its own ``stopped by`` line.
* **No interpreter teardown after a stop**: once the command's clean-up ran and its last
  line is printed, :func:`end_process` ends the process at once. Tearing down Qt, liblsl and
  every module took 0.5-3 s on a loaded machine, and the watchdog (a daemon thread, frozen
  while the interpreter finalises) could no longer bound it.
* **Child processes are reaped** (:func:`reap_children`): ``simulate``'s joblib workers are
  terminated, never orphaned.

A second signal while stopping ends the process at once (the user insists).

Qt runs its own C++ event loop, in which Python signal handlers only run when some Python code
happens to execute. :func:`qt_wakeup` installs a wakeup file descriptor watched by a
``QSocketNotifier``, so a handler runs within milliseconds of the signal, even in an idle
window.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

#: Seconds from the first signal until the process ends, cleaned up or not.
STOP_GRACE = 1.8
#: Seconds the watchdog waits on top of :data:`STOP_GRACE` for an :func:`essential` section.
ESSENTIAL_GRACE = 3.0
#: Seconds the watchdog leaves the command, once its essential sections ended, to say how it
#: stopped and end by itself (what is left is printing that line).
LAST_WORD_GRACE = 0.5
#: Signals handled by the policy.
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """Raised in the main thread when SIGINT or SIGTERM arrives.

    A subclass of :class:`KeyboardInterrupt`, so code that already treats Ctrl-C as "stop"
    treats SIGTERM the same way.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def name(self) -> str:
        """``"SIGINT"`` or ``"SIGTERM"``."""
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        """``128 + signum``, what a shell reports for a process ended by this signal."""
        return 128 + self.signum


class _State:
    def __init__(self) -> None:
        self.requested: int | None = None
        self.requested_at: float | None = None
        self.callbacks: list[Callable[[int], None]] = []
        self.grace: float | None = STOP_GRACE
        self.prog = "errp-irl"
        self.watchdog: threading.Thread | None = None
        self.essential = 0  # sections the watchdog waits for (guarded by ``done``)
        self.done = threading.Condition()


_state = _State()


@contextlib.contextmanager
def policy(prog: str = "errp-irl", grace: float | None = STOP_GRACE) -> Iterator[None]:
    """Handle SIGINT and SIGTERM by the policy inside this block (main thread only).

    The previous handlers are restored on leaving, so the command line can be run in-process
    (tests). A watchdog started by a signal keeps running after the block: if the
    interpreter's own shutdown hangs, it still ends the process. ``grace=None``: no watchdog
    (a test that must not end its own process).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state.prog = prog
    _state.grace = grace
    _state.requested = None
    _state.requested_at = None
    previous = {
        sig: signal.signal(sig, _handler)
        for sig in SIGNALS
        # nohup: the user asked for the command to outlive its terminal
        if not (sig == signal.SIGHUP and signal.getsignal(sig) == signal.SIG_IGN)
    }
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _state.requested = None  # heard and handled: nothing left to raise


def requested() -> int | None:
    """The signal received so far (``None``: none)."""
    return _state.requested


def raise_if_requested() -> None:
    """Raise :class:`Interrupted` if a signal arrived during a deferred section."""
    if _state.requested is not None and not _state.callbacks:
        raise Interrupted(_state.requested)


@contextlib.contextmanager
def deferred(callback: Callable[[int], None] | None = None) -> Iterator[None]:
    """Within this block a signal calls ``callback(signum)`` instead of raising.

    On leaving the block, a signal received inside it is raised as :class:`Interrupted`
    (unless the block is itself leaving with an exception).
    """
    cb = callback if callback is not None else _ignore
    _state.callbacks.append(cb)
    try:
        yield
    finally:
        _state.callbacks.remove(cb)
    raise_if_requested()


def _ignore(signum: int) -> None:
    return None


@contextlib.contextmanager
def essential() -> Iterator[None]:
    """A stop's forced exit waits for this block (at most :data:`ESSENTIAL_GRACE` s more).

    For the few things a stop must finish: a session's clean-up up to its ``summary.json``.
    Signals are handled as usual inside it (this does not defer them).
    """
    with _state.done:
        _state.essential += 1
    try:
        yield
    finally:
        with _state.done:
            _state.essential -= 1
            _state.done.notify_all()


def end_process(status: int) -> None:
    """End this process now with ``status``, after a stop whose clean-up has run.

    Flushes the standard streams and the log handlers, then skips the interpreter's
    teardown (``os._exit``): every file the command wrote is closed by then.
    """
    import logging

    with contextlib.suppress(Exception):
        logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


def _handler(signum: int, frame: Any) -> None:
    if _state.requested is not None:
        # A second signal while stopping: the user insists.
        _force_exit(signum, "a second signal while it stopped")
    _state.requested = signum
    _state.requested_at = time.monotonic()
    _start_watchdog(signum)
    if _state.callbacks:
        for cb in list(reversed(_state.callbacks)):
            cb(signum)
        return
    raise Interrupted(signum)


def _start_watchdog(signum: int) -> None:
    grace = _state.grace
    if grace is None:
        return

    def watch() -> None:
        time.sleep(grace)
        with _state.done:
            waited = _state.essential > 0
            finished = _state.done.wait_for(lambda: _state.essential == 0, ESSENTIAL_GRACE)
        if waited and finished:
            # The essential part (a session's summary.json) is written: the command's own
            # "stopped by" line is a moment away; let it be the last word.
            time.sleep(LAST_WORD_GRACE)
        seconds = time.monotonic() - (_state.requested_at or time.monotonic())
        if waited and not finished:
            why = f"what it must finish (a summary.json) had not ended {seconds:.1f} s after it"
        else:
            why = f"its clean-up had not ended {seconds:.1f} s after the signal"
        _force_exit(signum, why)

    _state.watchdog = threading.Thread(target=watch, name="stop-watchdog", daemon=True)
    _state.watchdog.start()


def _force_exit(signum: int, why: str) -> None:
    """End the process now; its last line says what stopped it and why it was forced."""
    name = signal.Signals(signum).name
    with contextlib.suppress(Exception):
        sys.stderr.write(f"{_state.prog}: stopped by {name}, forced exit: {why}\n")
        sys.stderr.flush()
    reap_children()
    os._exit(128 + signum)


def reap_children(timeout: float = 0.5) -> int:
    """Terminate (then kill) every child process of this one; return how many there were."""
    import psutil

    try:
        children = psutil.Process().children(recursive=True)
    except psutil.Error:
        return 0
    for child in children:
        with contextlib.suppress(psutil.Error):
            child.terminate()
    _, alive = psutil.wait_procs(children, timeout=timeout)
    for child in alive:
        with contextlib.suppress(psutil.Error):
            child.kill()
    psutil.wait_procs(alive, timeout=timeout)
    return len(children)


@contextlib.contextmanager
def qt_wakeup() -> Iterator[None]:
    """Let Python signal handlers run promptly while a Qt event loop runs.

    Use inside :func:`deferred` (a handler must not raise inside a Qt slot). Requires a
    ``QCoreApplication`` to exist.
    """
    from PySide6 import QtCore

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    rsock, wsock = socket.socketpair()
    rsock.setblocking(False)
    wsock.setblocking(False)
    previous = signal.set_wakeup_fd(wsock.fileno(), warn_on_full_buffer=False)
    notifier = QtCore.QSocketNotifier(rsock.fileno(), QtCore.QSocketNotifier.Type.Read)

    def drain() -> None:
        # Running any Python code here lets the interpreter call the pending handler.
        with contextlib.suppress(OSError):
            while rsock.recv(64):
                pass

    notifier.activated.connect(drain)
    try:
        yield
    finally:
        notifier.setEnabled(False)
        signal.set_wakeup_fd(previous)
        rsock.close()
        wsock.close()
