"""A light sensor made of the X server: reads one pixel of a window as fast as it can.

Where no photodiode is taped to the screen (a test machine, Xvfb), this process stands in
for one: it asks the X server for the pixel under the participant window's photodiode patch
(one ``xcb_get_image`` round trip, ~0.2 ms under Xvfb) and publishes its brightness on an LSL
stream, stamped with the midpoint of the round trip. What it sees is what the X server holds,
i.e. what a compositor would scan out: everything after the frame swap up to the screen, minus
the screen itself. It needs a real X display (``QT_QPA_PLATFORM=xcb``); it runs in its own
process so that polling never competes with the window it watches for the interpreter.

Run: ``python -m app.gui.screen_sensor WINDOW_ID X Y STREAM_NAME [SECONDS]``.
"""

from __future__ import annotations

import signal
import sys
import time

import pylsl

#: Stream type of the emulated sensor (an auxiliary channel, as on an amplifier).
SENSOR_TYPE = "Aux"


def sensor_outlet(name: str) -> pylsl.StreamOutlet:
    """One float32 channel ``photodiode`` (brightness 0–255), irregular rate."""
    info = pylsl.StreamInfo(name, SENSOR_TYPE, 1, pylsl.IRREGULAR_RATE, "float32", name)
    ch = info.desc().append_child("channels").append_child("channel")
    ch.append_child_value("label", "photodiode")
    ch.append_child_value("unit", "brightness")
    ch.append_child_value("type", "AUX")
    info.desc().append_child_value("manufacturer", "errp-irl screen sensor")
    return pylsl.StreamOutlet(info, chunk_size=1)


def run(window_id: int, x: int, y: int, name: str, seconds: float) -> int:
    """Poll the pixel for ``seconds`` (or until SIGTERM) and publish it."""
    from PySide6 import QtGui

    app = QtGui.QGuiApplication(["screen-sensor"])
    if app.platformName() != "xcb":
        print("screen sensor: needs an X display (QT_QPA_PLATFORM=xcb)", file=sys.stderr)
        return 2
    screen = app.primaryScreen()
    outlet = sensor_outlet(name)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    end = time.perf_counter() + seconds
    while not stop["now"] and time.perf_counter() < end:
        t0 = pylsl.local_clock()
        img = screen.grabWindow(window_id, x, y, 1, 1).toImage()
        t1 = pylsl.local_clock()
        if img.isNull():
            time.sleep(0.001)
            continue
        outlet.push_sample([float(QtGui.QColor(img.pixel(0, 0)).value())], (t0 + t1) / 2)
    return 0


if __name__ == "__main__":  # pragma: no cover
    wid, px, py, stream = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    sys.exit(run(wid, px, py, stream, float(sys.argv[5]) if len(sys.argv) > 5 else 3600.0))
