"""Benchmark: marker time vs what the participant sees, frame-locked vs timer-driven.

Moves are sent from a worker thread (as the session does) at random intervals, to a
:class:`~app.gui.participant.ParticipantWindow` with its photodiode patch:

- ``timer``: the peer. The marker is stamped when the move is sent; the window redraws
  every ``--refresh-ms`` on a Qt timer and the move appears at the next tick.
- ``frame-locked``: the move is painted on demand and its marker is the time of the first
  frame showing it (``frameSwapped``), as a session with a participant display does.

For each move: marker → frame-swap lag (the first frame showing the move). With a real X
display (``QT_QPA_PLATFORM=xcb``, e.g. under ``xvfb-run``) and ``--sensor``, an emulated
photodiode (:mod:`app.gui.screen_sensor`, a separate process reading the patch's pixel from
the X server) also gives marker → light lag. Jitter = ``|lag - median lag|``.

Run: ``python bench/bench_display.py [--moves 200] [--sensor]`` (offscreen or under
``xvfb-run -a -s "-screen 0 1280x1024x24" env QT_QPA_PLATFORM=xcb python ...``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import pylsl


def run_mode(mode: str, moves: int, refresh_ms: int, sensor: bool, seed: int) -> dict:
    from PySide6 import QtCore, QtWidgets

    from app.analysis.display_timing import light_changes, match_lags, summarize_lags
    from app.gui.display_check import (
        SensorReader,
        run_moves,
        show_window,
        start_screen_sensor,
        swap_lags,
    )
    from app.gui.participant import ParticipantWindow
    from app.session.state import GridGeometry

    app = QtWidgets.QApplication.instance()
    win = ParticipantWindow(GridGeometry(), pylsl.local_clock, photodiode=True)
    win.resize(400, 400)
    show_window(win, None, False)
    proc = reader = None
    if sensor:
        name = f"bench-display-sensor-{os.getpid()}-{mode}"
        proc = start_screen_sensor(win, name)
        reader = SensorReader(name, None, 10.0)
        reader.wait_for_data(0.5, 10.0)
    timer = QtCore.QTimer()
    if mode == "timer":
        timer.setInterval(refresh_ms)
        timer.timeout.connect(win.request_frame)
        timer.start()
    markers = run_moves(
        win,
        moves,
        (0.12, 0.3),  # not locked to the refresh period, so every phase of it occurs
        np.random.default_rng(seed),
        frame_locked=mode == "frame-locked",
        after_move=(lambda k, t: reader.pull()) if reader is not None else None,
    )
    timer.stop()
    out = {
        "mode": mode,
        "platform": app.platformName(),
        "graphics": str(win.rendererInterface().graphicsApi()).rsplit(".", 1)[-1],
        "moves": moves,
        "missed_frames": win.missed,
        "swap": summarize_lags(swap_lags(win, markers)).to_dict(),
    }
    if reader is not None:
        reader.wait_until(markers[-1][1] + 0.3, 5.0)
        reader.close()
        proc.terminate()
        proc.wait(5)
        stamps, values = reader.data()
        lags = match_lags(
            np.array([t for _, t in markers]),
            light_changes(stamps, values),
            window=(-0.05, refresh_ms / 1000 + 0.15),
        )
        out["sensor_rate_hz"] = float(values.size / (stamps[-1] - stamps[0]))
        out["light"] = summarize_lags(lags).to_dict()
    win.close_for_good()
    app.processEvents()
    return out


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=200)
    parser.add_argument("--refresh-ms", type=int, default=100, help="timer mode's period")
    parser.add_argument("--mode", choices=("both", "timer", "frame-locked"), default="both")
    parser.add_argument("--sensor", action="store_true", help="emulated photodiode (X only)")
    parser.add_argument("--graphics", choices=("auto", "opengl", "software"), default="auto")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    from PySide6 import QtWidgets

    from app.gui.participant import choose_graphics

    choose_graphics(args.graphics)
    QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    modes = ("frame-locked", "timer") if args.mode == "both" else (args.mode,)
    results = [run_mode(m, args.moves, args.refresh_ms, args.sensor, args.seed) for m in modes]
    load = os.getloadavg()[0]
    for r in results:
        swap = r["swap"]
        line = (
            f"{r['mode']:>12} [{r['platform']}/{r['graphics']}]: marker→swap median "
            f"{swap['offset_ms_median']:.3f} ms, jitter p99 {swap['jitter_ms_p99']:.3f} ms"
        )
        if "light" in r:
            light = r["light"]
            line += (
                f"; marker→light median {light['offset_ms_median']:.2f} ms, jitter median "
                f"{light['jitter_ms_median']:.2f} / p95 {light['jitter_ms_p95']:.2f} / p99 "
                f"{light['jitter_ms_p99']:.2f} ms "
                f"({light['n_matched']}/{r['moves']} seen, sensor {r['sensor_rate_hz']:.0f} Hz)"
            )
        print(line + f" [load average {load:.1f}]", file=sys.stderr)
    print(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()
