"""The participant window: frame-locked move times, only grid/agent/goal, the sensor check."""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pylsl
import pytest

pytest.importorskip("PySide6")

from app.analysis.display_timing import light_changes, match_lags, summarize_lags
from app.session.display import DisplayMove, ParticipantLink
from app.session.state import GridGeometry

pytestmark = pytest.mark.gui


@pytest.fixture(scope="module")
def qapp():
    from PySide6 import QtWidgets

    from app.gui.participant import choose_graphics

    choose_graphics("auto")
    return QtWidgets.QApplication.instance() or QtWidgets.QApplication([])


def _window(qapp, **kwargs):
    from app.gui.display_check import show_window
    from app.gui.participant import ParticipantWindow

    win = ParticipantWindow(GridGeometry(), pylsl.local_clock, **kwargs)
    win.resize(300, 300)
    show_window(win, None, False)
    return win


def test_show_move_returns_the_frame_swap_time_from_any_thread(qapp) -> None:
    from app.gui.display_check import run_moves

    win = _window(qapp, photodiode=True)
    stamps = run_moves(win, 6, (0.02, 0.05), np.random.default_rng(3), settle=0.05)
    frames = dict(win.frames)
    assert win.missed == 0
    for version, t in stamps:
        assert frames[version] == t  # the marker time is the first frame showing the move
    assert win.scene.agent == (0, 6)
    assert win.scene.photodiode is False  # toggled six times
    # The GUI thread itself (a step-driven session on Qt's loop) gets the same answer.
    t = win.show_move(DisplayMove(99, 0, 6, 1, 6, 1))
    assert dict(win.frames)[win.scene.version] == t
    win.close()


def test_link_stamps_presented_plus_offset_and_marks_placements(qapp) -> None:
    from agent.gridworld import GridWorld
    from app.streams.markers import MoveMarker, parse_move

    world = GridWorld()
    win = _window(qapp)
    published: list[tuple[str, float]] = []
    link = ParticipantLink(
        win,
        lambda text, t: published.append((text, t)),
        world.coords,
        lambda s, a: int(world.next_state[s, a]),
        offset_ms=12.5,
        start=world.start,
    )
    state = world.start_state
    stamp = link.present(MoveMarker(7, state, 2, *world.start))
    assert stamp == dict(win.frames)[win.scene.version] + 0.0125
    assert link.presented == [(7, stamp - 0.0125, stamp)]
    # The next rollout starts back at the start cell: a placement first, never a move.
    link.present(MoveMarker(8, state, 2, *world.start))
    texts = [t for t, _ in published]
    assert len(texts) == 1 and parse_move(texts[0]) is None and '"placement"' in texts[0]
    assert link.placements == 1 and win.scene.agent == (0, 1)
    link.pause(True)
    assert published[-1][0] == '{"event":"pause"}' and win.scene.paused
    win.close()


def _colours(img) -> np.ndarray:
    from PySide6 import QtGui

    img = img.convertToFormat(QtGui.QImage.Format.Format_RGB32)
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
    return arr[:, : img.width() * 4].reshape(img.height(), img.width(), 4)[..., :3]


def test_participant_sees_no_colour_and_a_pause(qapp, tmp_path: Path) -> None:
    """Grey levels only: nothing that could carry P(error) or the demonstrated path."""
    win = _window(qapp, photodiode=True)
    win.show_move(DisplayMove(0, 0, 0, 0, 1, 2))
    win.show_move(DisplayMove(-1, 0, 1, 3, 4, 2, placement=True))
    img = win.grabWindow()
    img.save(str(tmp_path / "participant.png"))
    px = _colours(img).astype(int)
    assert np.all(px[..., 0] == px[..., 1]) and np.all(px[..., 1] == px[..., 2])
    assert win.scene.placed and win.scene.photodiode is True  # a placement does not toggle
    win.show_pause(True)
    paused = _colours(win.grabWindow()).astype(int)
    assert paused.mean() < px.mean()  # dimmed under "pause"
    thumb = _colours(win.thumbnail(120, 120))
    assert thumb.shape == (120, 120, 3)
    win.close()


def test_revealed_demonstration_is_the_only_colour(qapp) -> None:
    win = _window(qapp, demonstration=((0, 0), (0, 1), (0, 2)))
    px = _colours(win.grabWindow()).astype(int)
    assert (np.abs(px[..., 2] - px[..., 0]) > 20).any()  # the path, bluish
    win.close()


def test_light_sensor_arithmetic() -> None:
    rng = np.random.default_rng(0)
    markers = np.cumsum(rng.uniform(0.3, 0.5, 50))
    true_lag = 0.0123 + rng.normal(0, 0.0003, markers.size)
    t = np.arange(0, markers[-1] + 1, 0.0005)
    level = np.searchsorted(markers + true_lag, t, side="right") % 2 * 200.0 + 10
    lags = match_lags(markers, light_changes(t, level))
    timing = summarize_lags(lags)
    assert timing.n_matched == 50
    assert timing.offset_ms_median == pytest.approx(12.3, abs=0.6)
    assert timing.jitter_ms_p99 < 1.5


class _EmulatedPhotodiode:
    """A real LSL aux stream (1 kHz) whose level flips ``lag`` after each display-check marker.

    It stands in for a photodiode on an amplifier's aux channel where there is no screen to
    look at (offscreen): it hears the markers over LSL like any recorder would.
    """

    def __init__(self, markers: str, name: str, lag: float) -> None:
        from app.streams.info import stream_info

        self.lag = lag
        self.outlet = pylsl.StreamOutlet(
            stream_info(name, "EEG", ["Fz", "Photo"], 1000.0, name, ch_types=["EEG", "AUX"])
        )
        self.markers = markers
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        inlet = None
        flips: list[float] = []
        t_next = pylsl.local_clock()
        while not self._stop.is_set():
            if inlet is None:
                found = pylsl.resolve_byprop("name", self.markers, 1, 0.1)
                if found:
                    inlet = pylsl.StreamInlet(found[0])
                    inlet.open_stream(5)
            else:
                _, stamps = inlet.pull_chunk(timeout=0.0)
                flips.extend(t + self.lag for t in stamps)
            # Samples up to 30 ms ago: a marker is on the wire for less than that.
            upto = pylsl.local_clock() - 0.03
            t = np.arange(t_next, upto, 0.001)
            if t.size:
                level = np.searchsorted(np.array(flips), t, side="right") % 2 * 3000.0
                data = np.column_stack([np.zeros(t.size), level]).astype(np.float32)
                self.outlet.push_chunk(data, t)
                t_next = t[-1] + 0.001
            time.sleep(0.005)

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(5)


@pytest.mark.lsl
@pytest.mark.slow  # a real-time sensor drill, ~6 s
def test_check_display_recovers_a_known_offset(
    qapp, capsys: pytest.CaptureFixture[str], source_id: str
) -> None:
    from app.cli import main

    prefix = source_id.replace("_", "-")
    diode = _EmulatedPhotodiode(f"{prefix}-display", f"{prefix}-amp", lag=0.0175)
    try:
        # The sensor's stream is on the network before the check looks for it.
        assert pylsl.resolve_byprop("name", f"{prefix}-amp", 1, 20.0)
        code = main(
            ["check-display", "--sensor-stream", f"{prefix}-amp", "--sensor-channel", "Photo",
             "--moves", "20", "--interval", "0.2", "--prefix", prefix, "--timeout", "20",
             "--json"]
        )  # fmt: skip
    finally:
        diode.stop()
    captured = capsys.readouterr()
    assert code == 0, captured.err
    doc = json.loads(captured.out)
    assert doc["n_matched"] == 20
    assert doc["offset_ms_median"] == pytest.approx(17.5, abs=1.5)
    assert doc["jitter_ms_p99"] < 2.0


def test_bench_display_smoke(qapp) -> None:
    sys.path.insert(0, str(Path(__file__).parents[3] / "bench"))
    try:
        import bench_display
    finally:
        sys.path.pop(0)
    results = bench_display.main(["--moves", "4", "--refresh-ms", "50"])
    locked, timer = results
    assert locked["mode"] == "frame-locked" and locked["swap"]["jitter_ms_p99"] == 0.0
    assert timer["swap"]["offset_ms_median"] > 0.0  # the timer shows moves late
