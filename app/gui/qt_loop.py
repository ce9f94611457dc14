"""The Qt loop around a session runner: the session in a worker thread, Qt in this one.

The session package never imports the GUI; the commands hand :func:`drive_in_window` (bound
with :func:`functools.partial`) to :func:`app.session.live.run_session` as its ``drive``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from app import signals
from app.errors import UserError
from app.gui.window import SessionWindow, ensure_app
from app.session.state import Ending


def interactive_display() -> bool:
    """Whether a window can be seen (not an offscreen Qt platform)."""
    return os.environ.get("QT_QPA_PLATFORM", "") not in ("offscreen", "minimal")


def drive_in_window(
    runner: Any,
    window: SessionWindow | None = None,
    wait_for_start: bool = False,
    participant: Any | None = None,
) -> None:
    """Run ``runner`` in a worker thread and show it in ``window``; return when it ends.

    With ``wait_for_start`` the first move waits for the window's Start button (a person
    gets ready first); closing the window stops the session (``runner.stop(Ending.STOPPED)``).
    ``participant`` (the participant's window) is shown as a thumbnail in the console.
    """
    from PySide6 import QtCore

    app = ensure_app()
    started = {"yes": False}

    def start() -> None:
        if not started["yes"]:
            started["yes"] = True
            runner.start_thread()

    win = window
    if win is None:
        win = SessionWindow(runner.snapshot)
        win.show()
    win.set_provider(runner.snapshot, on_start=start, on_pause=runner.pause, on_stop=runner.stop)
    if participant is not None:
        win.set_participant(participant)
    if wait_for_start:
        runner.core.message = "press Start when the participant is ready"
    else:
        start()
    loop = QtCore.QEventLoop()
    timer = QtCore.QTimer()
    timer.setInterval(100)

    def check() -> None:
        if not win.isVisible() and runner.running:
            runner.stop(Ending.STOPPED)  # the window was closed: end cleanly
        if started["yes"] and not runner.running:
            win.refresh()
            loop.quit()
        elif not started["yes"] and (not win.isVisible() or signals.requested() is not None):
            loop.quit()

    timer.timeout.connect(check)
    timer.start()
    # Ctrl-C / SIGTERM: the handler runs at once (wakeup fd) and never raises inside a Qt
    # slot; it quits the loop (not waiting for the next check), and the runner sees the request
    # at its next step and ends "interrupted".
    with signals.deferred(lambda signum: loop.quit()):
        with signals.qt_wakeup():
            loop.exec()
        timer.stop()
        app.processEvents()
        if not started["yes"]:
            if signals.requested() is not None:
                return  # stopped before Start: the signal is raised by the caller
            raise UserError("the session window was closed before Start was pressed")
    runner.join()


def wait_for_close(window: SessionWindow) -> None:
    """Keep the final state on screen until the user closes the window."""
    from PySide6 import QtCore

    window.timer.stop()  # the session is over: freeze its last picture
    window.status_label.setText(window.status_label.text() + " — close the window to exit")
    loop = QtCore.QEventLoop()
    timer = QtCore.QTimer()
    timer.setInterval(200)
    timer.timeout.connect(lambda: None if window.isVisible() else loop.quit())
    timer.start()
    # Ctrl-C here quits the loop (and is raised after it), never a traceback in a slot.
    with signals.deferred(lambda signum: loop.quit()), signals.qt_wakeup():
        loop.exec()
    timer.stop()


class DemoWindow:
    """The demo's one window over both phases (the ``view`` of :func:`run_demo`)."""

    def __init__(self, screenshot: Any = None, participant: Any | None = None) -> None:
        ensure_app()
        self.window = SessionWindow(None)
        self.window.show()
        self.screenshot = screenshot
        #: The participant's window (``app.gui.participant``), or ``None``.
        self.participant = participant

    def drive(self, runner: Any) -> None:
        drive_in_window(runner, self.window, participant=self.participant)

    def say(self, text: str) -> None:
        self.window.status_label.setText(text)
        self.window.repaint()

    def finish(self) -> None:
        if self.screenshot is not None:
            self.window.grab().save(str(self.screenshot))
            if self.participant is not None:
                shot = Path(self.screenshot)
                self.participant.grabWindow().save(
                    str(shot.with_name(f"{shot.stem}-participant{shot.suffix}"))
                )
        elif interactive_display():
            wait_for_close(self.window)

    def close(self) -> None:
        self.window.close()
        if self.participant is not None:
            self.participant.close_for_good()
