"""``errp-irl check-display``: measure the participant display's offset and jitter with a sensor."""

from __future__ import annotations

import argparse

HELP = (
    "show moves with the photodiode patch, record the light sensor against the markers, "
    "print the display offset (for display.offset_ms) and jitter"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the arguments."""
    sensor = parser.add_mutually_exclusive_group(required=True)
    sensor.add_argument(
        "--sensor-stream", metavar="NAME", help="LSL stream carrying the light sensor"
    )
    sensor.add_argument(
        "--screen-sensor",
        action="store_true",
        help="no photodiode: read the patch's pixel from the X server (X displays only)",
    )
    parser.add_argument("--sensor-channel", metavar="LABEL", help="the sensor's channel label")
    parser.add_argument("--moves", type=int, default=60, help="moves to show (60)")
    parser.add_argument(
        "--interval", type=float, default=0.5, help="mean seconds between moves (0.5)"
    )
    parser.add_argument("--participant-screen", type=int, default=None, metavar="N")
    parser.add_argument("--fullscreen", action="store_true", help="as in a session")
    parser.add_argument(
        "--graphics", choices=("auto", "opengl", "software"), default="auto", help="Qt Quick"
    )
    parser.add_argument("--prefix", default="errp-irl", help="marker stream {prefix}-display")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to find streams")


def run(args: argparse.Namespace) -> int | dict:
    """Measure and print offset and jitter."""
    import os

    import numpy as np
    import pylsl

    from app.errors import UserError

    if args.moves < 5:
        raise UserError(f"--moves must be at least 5, got {args.moves}")
    if not args.interval >= 0.1:
        raise UserError(f"--interval must be at least 0.1 s, got {args.interval:g}")
    from PySide6 import QtWidgets

    from app.analysis.display_timing import light_changes, match_lags, summarize_lags
    from app.gui.display_check import (
        SensorReader,
        run_moves,
        show_window,
        start_screen_sensor,
    )
    from app.gui.participant import ParticipantWindow, choose_graphics
    from app.session.state import GridGeometry
    from app.streams.markers import MARKER_TYPE

    choose_graphics(args.graphics)
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    window = ParticipantWindow(GridGeometry(), pylsl.local_clock, photodiode=True)
    proc = None
    reader = None
    info = pylsl.StreamInfo(
        f"{args.prefix}-display", MARKER_TYPE, 1, pylsl.IRREGULAR_RATE, "string", args.prefix
    )
    outlet = pylsl.StreamOutlet(info)  # LabRecorder beside the check records the markers too
    try:
        show_window(window, args.participant_screen, args.fullscreen)
        name = args.sensor_stream
        if args.screen_sensor:
            name = f"{args.prefix}-screen-sensor-{os.getpid()}"
            proc = start_screen_sensor(window, name)
        reader = SensorReader(name, args.sensor_channel, args.timeout)
        reader.wait_for_data(0.5, args.timeout)
        print(
            f"showing {args.moves} moves, sensor {name!r} channel {reader.channel!r}",
            flush=True,
        )

        def after_move(k: int, t: float) -> None:
            outlet.push_sample([f"display-check {k}"], t)
            reader.pull()

        half = args.interval / 2
        markers = run_moves(
            window,
            args.moves,
            (args.interval - half, args.interval + half),
            np.random.default_rng(),
            after_move=after_move,
        )
        reader.wait_until(markers[-1][1] + 0.3, args.timeout)
    finally:
        if reader is not None:
            reader.close()
        if proc is not None:
            proc.terminate()
            proc.wait(5)
        window.close()
        window.destroy()  # its render loop goes before the application does
        app.processEvents()
    times, values = reader.data()
    # A light change belongs to a marker if it comes before the next move could.
    search = (-0.05, min(0.25, 0.8 * half))
    lags = match_lags(np.array([t for _, t in markers]), light_changes(times, values), search)
    timing = summarize_lags(lags)
    print(
        f"display offset {timing.offset_ms_median:.2f} ms (light after frame swap), jitter "
        f"median {timing.jitter_ms_median:.2f} ms, p99 {timing.jitter_ms_p99:.2f} ms; "
        f"{timing.n_matched}/{timing.n_markers} moves seen by the sensor"
    )
    print(f"put into the session config:  [display]  offset_ms = {timing.offset_ms_median:.1f}")
    if timing.n_matched < timing.n_markers * 0.9:
        print("warning: the sensor missed more than 10 % of the moves: check its placement")
    return {
        **timing.to_dict(),
        "sensor": name,
        "channel": reader.channel,
        "missed_frames": window.missed,
        "lags_ms": [None if not np.isfinite(x) else round(x * 1000, 3) for x in lags],
    }
