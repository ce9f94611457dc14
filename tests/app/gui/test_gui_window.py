"""The session window draws a snapshot: grid, demonstration, coloured moves and traces."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyqtgraph")
pytest.importorskip("PySide6")

from app.session.state import MoveRecord, SessionSnapshot, StreamHealth

pytestmark = pytest.mark.gui


def _snapshot(rng: np.random.Generator) -> SessionSnapshot:
    demo = [(0, y) for y in range(10)]
    moves = []
    # Walk up x=0 with a detour to the right at y=3 (an error the subject noticed).
    path = [(0, y, 2) for y in range(3)] + [(0, 3, 1), (1, 3, 0)] + [(0, y, 2) for y in range(3, 9)]
    path.append((0, 9, 4))

    def move(i: int, x: int, y: int, a: int, **kw) -> MoveRecord:
        t = 1.5 * i
        return MoveRecord(i, 1, 0, a, 0, x, y, t, t + 0.8, t + 1.8, "online", **kw)

    for i, (x, y, a) in enumerate(path):
        err = (x, y, a) in {(0, 3, 1), (1, 3, 0)}
        moves.append(move(i, x, y, a, p_error=0.9 if err else 0.1, truth=err))
    moves.append(move(len(path), 0, 0, 2, reason="gap"))
    t = np.arange(0, 4, 1 / 128)
    eeg = rng.normal(0, 5, (4, t.size)) + 10 * np.sin(2 * np.pi * 10 * t)
    return SessionSnapshot(
        mode="online",
        status="running",
        message="iteration 3",
        time=20.0,
        demonstration=demo,
        agent=(0, 5),
        moves=moves,
        irl_t=[2.1, 1.2, 0.4, 0.05],
        irl_converged=True,
        eeg_times=t,
        eeg=eeg,
        eeg_labels=["Fz", "FCz", "Cz", "Pz"],
        health=StreamHealth("synth", True, 512.0, 511.8, 0, 0, 2.0, 5.0),
        decision_latency_ms=[3.0, 4.0, 5.0],
    )


def _count_colour(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> int:
    diff = np.abs(img[..., :3].astype(int) - np.array(rgb)[None, None, :])
    return int(np.all(diff < tol, axis=-1).sum())


def test_window_draws_grid_moves_and_traces(tmp_path: Path, rng: np.random.Generator) -> None:
    from PySide6 import QtGui

    from app.gui.window import SessionWindow, ensure_app

    app = ensure_app()
    snap = _snapshot(rng)
    paused = []
    win = SessionWindow(lambda: snap, on_pause=paused.append)
    win.show()
    win.refresh()
    app.processEvents()
    out = tmp_path / "gui.png"
    assert win.grab().save(str(out))
    assert out.stat().st_size > 10_000

    # The view holds what the snapshot says.
    assert len(win._moves_scatter.data) == len(snap.latest_by_state_action())
    assert len(win._scope_curves) == 4
    assert win._scope_curves[0].getData()[0].size == snap.eeg_times.size
    assert list(win._irl_curve.getData()[1]) == snap.irl_t
    assert "undecoded 1" in win.health_label.text()
    assert "running" in win.status_label.text()

    # And it is on screen: the grid plot shows the blue demonstration, red and green moves.
    grid_img = win.grid_plot.grab().toImage().convertToFormat(QtGui.QImage.Format_RGBA8888)
    w, h = grid_img.width(), grid_img.height()
    arr = np.frombuffer(grid_img.constBits(), dtype=np.uint8).reshape(h, grid_img.bytesPerLine())
    arr = arr[:, : 4 * w].reshape(h, w, 4)
    assert _count_colour(arr, (220, 40, 40)) > 20  # erroneous moves
    assert _count_colour(arr, (80, 176, 56)) > 50  # correct moves (P = 0.1)
    assert _count_colour(arr, (150, 175, 240), tol=45) > 200  # the demonstration band

    win.pause_button.click()
    assert paused == [True]
    win.close()


def test_scope_traces_never_overlap(rng: np.random.Generator) -> None:
    from app.gui.window import scope_spacing

    quiet = rng.normal(0, 3, (4, 512))
    assert scope_spacing(quiet, 40.0) == 40.0  # the least spacing
    blink = quiet.copy()
    blink[0, 100:150] += 300.0  # a 300 µV blink on one channel
    wide = scope_spacing(blink, 40.0)
    lo, hi = np.percentile(blink, [0.5, 99.5], axis=1)
    assert wide >= (hi - lo).max()  # the traces keep apart
    assert scope_spacing(quiet, wide) == 40.0  # and close up again once it is over


def test_console_shows_the_montage_check(rng: np.random.Generator) -> None:
    from dataclasses import replace

    from app.gui.window import SessionWindow, ensure_app

    ensure_app()
    verdict = "FAIL: bad channels: " + ", ".join(f"C{i} (noisy, 1{i}0 µV)" for i in range(12))
    win = SessionWindow(None)
    win.show_snapshot(replace(_snapshot(rng), montage_check=verdict))
    line = win.health_label.text().splitlines()[-1]
    assert line.startswith("montage check: FAIL: bad channels: C0 (noisy, 100 µV)")
    assert line.endswith(", …") and "µV)" in line.split(", ")[-2]  # cut between channels
    win.close()
