"""Measuring a participant display: show moves, read a light sensor, compare with the markers.

Used by ``errp-irl check-display`` (a photodiode on an aux channel, or the X-server sensor of
:mod:`app.gui.screen_sensor`) and by ``bench/bench_display.py`` (which also measures the
timer-driven redraw the session used before there was a participant window).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
import pylsl

from app.errors import UserError
from app.gui.participant import ParticipantWindow
from app.session.display import DisplayMove


def run_moves(
    window: ParticipantWindow,
    moves: int,
    interval: tuple[float, float],
    rng: np.random.Generator,
    *,
    frame_locked: bool = True,
    now: Callable[[], float] = pylsl.local_clock,
    after_move: Callable[[int, float], None] | None = None,
    settle: float = 0.4,
) -> list[tuple[int, float]]:
    """Show ``moves`` moves from a worker thread while this (GUI) thread runs Qt.

    Parameters
    ----------
    window : ParticipantWindow
        Shown already.
    moves : int
        How many moves (the agent walks up and down column 0).
    interval : (float, float)
        Seconds between moves, drawn uniformly (not locked to any refresh period).
    rng : numpy.random.Generator
        Draws the intervals.
    frame_locked : bool
        ``True``: :meth:`ParticipantWindow.show_move` and its frame time; ``False``: the
        timer-driven model (marker stamped at sending, the scene only staged).
    now : callable
        Clock of the timer-driven markers.
    after_move : callable, optional
        ``after_move(k, marker_time)`` in the worker after each move (publish, pull).
    settle : float
        Seconds to wait after the last move (its light).

    Returns
    -------
    list of (scene version, marker time)
    """
    from PySide6 import QtCore, QtGui

    app = QtGui.QGuiApplication.instance()
    height = window.scene.grid.height
    markers: list[tuple[int, float]] = []
    done = threading.Event()
    failed: list[BaseException] = []

    def worker() -> None:
        try:
            y = 0
            for k in range(moves):
                time.sleep(float(rng.uniform(*interval)))
                ny = (y + 1) % height
                move = DisplayMove(k, 0, y, 0, ny, 2)
                y = ny
                if frame_locked:
                    t = window.show_move(move)
                    version = window.scene.version
                else:
                    t = now()
                    version = window.stage_move(move)
                markers.append((version, t))
                if after_move is not None:
                    after_move(k, t)
            time.sleep(settle)
        except BaseException as exc:  # re-raised in the caller's thread below
            failed.append(exc)
        finally:
            done.set()

    threading.Thread(target=worker, name="display-check", daemon=True).start()
    while not done.is_set():
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 20)
        done.wait(0.001)
    if failed:
        raise failed[0]
    return markers


def swap_lags(window: ParticipantWindow, markers: list[tuple[int, float]]) -> np.ndarray:
    """Seconds from each marker to the first frame swap showing its scene version (NaN: none)."""
    frames = dict(window.frames)
    versions = np.array(sorted(frames))
    swaps = np.array([frames[v] for v in versions])
    lags = np.full(len(markers), np.nan)
    for i, (version, t) in enumerate(markers):
        j = np.searchsorted(versions, version)
        if j < versions.size:
            lags[i] = swaps[j] - t
    return lags


class SensorReader:
    """Accumulates one channel of a light-sensor stream (photodiode on an aux channel).

    Parameters
    ----------
    name : str
        LSL stream name (any type: an amplifier's EEG stream with an aux channel, or the
        screen sensor's ``Aux`` stream).
    channel : str, optional
        Channel label; default the stream's only channel (refused if it has several).
    timeout : float
        Seconds to wait for the stream.
    """

    def __init__(self, name: str, channel: str | None = None, timeout: float = 10.0) -> None:
        from app.streams.inlet import Inlet

        # Samples of an irregular sensor stream are buffered in hundreds: 60 s at ~5 kHz.
        self._inlet = Inlet(name=name, timeout=timeout, max_buflen=3000, fixed_offset=True)
        self._inlet.open()
        labels = list(self._inlet.description.ch_names)
        if channel is None:
            if len(labels) != 1:
                self._inlet.close()
                raise UserError(
                    f"stream {name!r} has {len(labels)} channels: name the sensor's with "
                    f"--sensor-channel (one of {', '.join(labels)})"
                )
            channel = labels[0]
        if channel not in labels:
            self._inlet.close()
            raise UserError(
                f"stream {name!r} has no channel {channel!r}: it has {', '.join(labels)}"
            )
        self.channel = channel
        self._index = labels.index(channel)
        self._values: list[np.ndarray] = []
        self._stamps: list[float] = []

    def wait_for_data(self, seconds: float, timeout: float) -> None:
        """Block until the sensor has delivered ``seconds`` of data (it is looking)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pull()
            if len(self._stamps) > 1 and self._stamps[-1] - self._stamps[0] >= seconds:
                return
            time.sleep(0.02)
        raise UserError("the light sensor's stream delivers no samples: is it running?")

    def wait_until(self, t: float, timeout: float) -> None:
        """Block until the sensor has delivered data up to time ``t`` (or ``timeout`` s)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pull()
            if self._stamps and self._stamps[-1] >= t:
                return
            time.sleep(0.02)

    def pull(self) -> None:
        """Take everything the stream delivered so far (never waits)."""
        values, stamps = self._inlet.pull(timeout=0.0, max_samples=100_000)
        if len(stamps):
            self._values.append(np.asarray(values, dtype=np.float64)[:, self._index])
            self._stamps.extend(np.asarray(stamps, dtype=np.float64).tolist())

    def data(self) -> tuple[np.ndarray, np.ndarray]:
        """``(times, values)`` read so far."""
        values = np.concatenate(self._values) if self._values else np.zeros(0)
        return np.asarray(self._stamps), values

    def close(self) -> None:
        self._inlet.close()


def start_screen_sensor(window: ParticipantWindow, name: str) -> subprocess.Popen:
    """Start :mod:`app.gui.screen_sensor` on the window's photodiode patch (X displays only)."""
    from PySide6 import QtGui

    if QtGui.QGuiApplication.platformName() != "xcb":
        raise UserError(
            "--screen-sensor reads the screen through the X server: run on an X display "
            "(e.g. xvfb-run -a env QT_QPA_PLATFORM=xcb errp-irl check-display ...)"
        )
    x, y = 2, int(window.height() * window.devicePixelRatio()) - 3  # inside the patch
    cmd = [sys.executable, "-m", "app.gui.screen_sensor", str(int(window.winId()))]
    return subprocess.Popen([*cmd, str(x), str(y), name])


def show_window(window: ParticipantWindow, screen: int | None, fullscreen: bool) -> None:
    """Show ``window`` and let Qt present its first frame."""
    from PySide6 import QtGui

    window.show_on(screen, fullscreen)
    app = QtGui.QGuiApplication.instance()
    end = time.perf_counter() + 0.5
    while time.perf_counter() < end or not window.frames:
        app.processEvents()
        if time.perf_counter() > end + 5:
            raise UserError("the participant window presented no frame: is it on screen?")
