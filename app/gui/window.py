"""The session window: a pure view over :class:`app.session.state.SessionSnapshot`.

The window never talks to streams. A Qt timer asks a *provider* callable for the latest
snapshot (which the session builds under its own lock, in microseconds) and redraws; the
acquisition and decoding threads never wait for the GUI. Start / Pause / Stop call back into
whatever controls the session.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from agent.gridworld import ACTIONS
from app.session.state import SessionSnapshot, Status

#: Where a move's marker is drawn relative to its cell centre, and with which symbol.
_ACTION_GLYPH = {
    "left": ((-0.3, 0.0), "t3"),
    "right": ((0.3, 0.0), "t2"),
    "up": ((0.0, 0.3), "t1"),
    "down": ((0.0, -0.3), "t"),
    "final": ((0.0, 0.0), "s"),
}

_SCOPE_SPACING_UV = 40.0  # least distance between two scope traces
_NICE_UV = (10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0)
_UNDECIDED = (150, 150, 150, 200)
_COLORMAP = pg.ColorMap(
    pos=np.array([0.0, 0.5, 1.0]),
    color=np.array([[40, 170, 60, 255], [240, 200, 40, 255], [220, 40, 40, 255]], dtype=np.ubyte),
)


def ensure_app() -> QtWidgets.QApplication:
    """Return the running ``QApplication``, creating one if needed."""
    from app.gui.qt_messages import install

    install()
    # Also when another part (the participant window) created the application first.
    pg.setConfigOptions(antialias=True, background="w", foreground="k")
    app = QtWidgets.QApplication.instance()
    if app is None:
        app = QtWidgets.QApplication([])
    return app  # type: ignore[return-value]


_BRUSHES: dict[object, object] = {}
_PENS: dict[object, object] = {}


def _brush(rgba: tuple[int, int, int, int]):
    """A cached ``QBrush`` (building one per spot per frame is what makes scatters slow)."""
    b = _BRUSHES.get(rgba)
    if b is None:
        b = _BRUSHES[rgba] = pg.mkBrush(*rgba)
    return b


def _pen(rgb: tuple[int, int, int]):
    p = _PENS.get(rgb)
    if p is None:
        p = _PENS[rgb] = pg.mkPen(rgb, width=1)
    return p


def p_error_brush(p: float | None) -> tuple[int, int, int, int]:
    """RGBA colour for a decoded P(error): green (0) → yellow → red (1); grey if unknown."""
    if p is None or not np.isfinite(p):
        return _UNDECIDED
    r, g, b, a = _COLORMAP.map(np.array([float(np.clip(p, 0.0, 1.0))]), mode="byte")[0]
    return int(r), int(g), int(b), int(a)


class SessionWindow(QtWidgets.QMainWindow):
    """Grid, EEG scope, P(error) per move, IRL convergence, stream health and controls.

    Parameters
    ----------
    provider : callable returning SessionSnapshot, optional
        Called by the refresh timer; ``None`` means the caller pushes snapshots through
        :meth:`show_snapshot` itself.
    on_start, on_pause, on_stop : callable, optional
        Called when the corresponding button is pressed (``on_pause`` gets ``True`` to
        pause and ``False`` to resume).
    refresh_ms : int
        Refresh period of the timer.
    """

    def __init__(
        self,
        provider: Callable[[], SessionSnapshot] | None = None,
        *,
        on_start: Callable[[], None] | None = None,
        on_pause: Callable[[bool], None] | None = None,
        on_stop: Callable[[], None] | None = None,
        refresh_ms: int = 100,
    ) -> None:
        super().__init__()
        self.setWindowTitle("errp-irl session")
        self.resize(1280, 800)
        self._provider = provider
        self._on_start, self._on_pause, self._on_stop = on_start, on_pause, on_stop
        self._last: SessionSnapshot | None = None
        self._grid_key: object = None
        self._content_key: object = None

        central = QtWidgets.QWidget()
        layout = QtWidgets.QGridLayout(central)
        self.setCentralWidget(central)

        self.grid_plot = pg.PlotWidget(
            title="Gridworld: demonstration (blue), moves by P(error): green 0 → red 1"
        )
        self.grid_plot.setAspectLocked(True)
        self.grid_plot.hideAxis("left")
        self.grid_plot.hideAxis("bottom")
        self.grid_plot.setMouseEnabled(False, False)
        self._grid_lines = pg.PlotDataItem(pen=pg.mkPen((180, 180, 180), width=1), connect="pairs")
        self._demo_line = pg.PlotDataItem(pen=pg.mkPen((60, 110, 230, 150), width=10))
        self._moves_scatter = pg.ScatterPlotItem(size=14, pxMode=True)
        self._agent = pg.ScatterPlotItem(
            size=26, symbol="o", brush=pg.mkBrush(30, 30, 30, 220), pen=pg.mkPen("w", width=2)
        )
        self._start_text = pg.TextItem(html="<b>S</b>", anchor=(0.5, 0.5))
        self._goal_text = pg.TextItem(html="<b>G</b>", anchor=(0.5, 0.5))
        self._start_text.setZValue(10)
        self._goal_text.setZValue(10)
        # What the move colours mean (P(error) 0 → 1), beside the grid.
        self._colour_bar = pg.ColorBarItem(
            values=(0.0, 1.0), colorMap=_COLORMAP, label="P(error)", interactive=False, width=14
        )
        self._colour_bar.axis.setTicks([[(0.0, "0"), (0.5, ".5"), (1.0, "1")]])
        self._colour_bar.axis.setWidth(34)
        self.grid_plot.getPlotItem().layout.addItem(self._colour_bar, 2, 5)
        for item in (
            self._grid_lines,
            self._demo_line,
            self._moves_scatter,
            self._agent,
            self._start_text,
            self._goal_text,
        ):
            self.grid_plot.addItem(item)

        # What the participant sees, small, in the grid's top-left corner.
        self._participant = None
        self._participant_version = -1
        self.participant_thumb = QtWidgets.QLabel(self.grid_plot)
        self.participant_thumb.setStyleSheet("border: 1px solid #888;")
        self.participant_thumb.move(8, 34)
        self.participant_thumb.hide()

        self.scope_plot = pg.PlotWidget(title="EEG (µV), last seconds")
        self.scope_plot.setLabel("bottom", "time relative to now (s)")
        self.scope_plot.hideAxis("left")
        self._scope_curves: list[pg.PlotDataItem] = []
        self._scope_labels: list[pg.TextItem] = []
        self._scope_spacing = _SCOPE_SPACING_UV
        self._scale_bar = pg.PlotDataItem(pen=pg.mkPen((0, 0, 0), width=3))
        self._scale_text = pg.TextItem("", color=(0, 0, 0), anchor=(1.05, 0.5))
        self.scope_plot.addItem(self._scale_bar)
        self.scope_plot.addItem(self._scale_text)

        self.perr_plot = pg.PlotWidget(
            title="Decoded P(error) per move (red: error, green: correct by ground truth)"
        )
        self.perr_plot.setLabel("bottom", "move id")
        self.perr_plot.setYRange(-0.05, 1.05)
        self._threshold_line = self.perr_plot.addLine(
            y=0.5, pen=pg.mkPen((120, 120, 120), style=QtCore.Qt.DashLine)
        )
        self._perr_scatter = pg.ScatterPlotItem(size=8, pxMode=True)
        self.perr_plot.addItem(self._perr_scatter)

        self.irl_plot = pg.PlotWidget(title="IRL convergence: t per iteration")
        self.irl_plot.setLabel("bottom", "iteration")
        self._irl_curve = pg.PlotDataItem(
            pen=pg.mkPen((60, 110, 230), width=2), symbol="o", symbolSize=7
        )
        self.irl_plot.addItem(self._irl_curve)

        self.status_label = QtWidgets.QLabel(Status.IDLE)
        self.status_label.setStyleSheet("font-weight: bold;")
        # Wrapped between words (never inside a figure), so a long message cannot widen
        # the grid's column and squeeze the plots.
        self.status_label.setWordWrap(True)
        self.health_label = QtWidgets.QLabel("")
        # One fact per line, never wrapped inside one (a number split over two lines).
        self.health_label.setWordWrap(False)
        self.start_button = QtWidgets.QPushButton("Start")
        self.pause_button = QtWidgets.QPushButton("Pause")
        self.pause_button.setCheckable(True)
        self.stop_button = QtWidgets.QPushButton("Stop")
        self.start_button.clicked.connect(self._start_clicked)
        self.pause_button.toggled.connect(self._pause_toggled)
        self.stop_button.clicked.connect(self._stop_clicked)

        controls = QtWidgets.QHBoxLayout()
        for w in (self.start_button, self.pause_button, self.stop_button):
            controls.addWidget(w)
        controls.addWidget(self.status_label, stretch=1)

        layout.addWidget(self.grid_plot, 0, 0, 3, 1)
        layout.addWidget(self.scope_plot, 0, 1)
        layout.addWidget(self.perr_plot, 1, 1)
        layout.addWidget(self.irl_plot, 2, 1)
        layout.addLayout(controls, 3, 0)
        layout.addWidget(self.health_label, 3, 1)
        layout.setColumnStretch(0, 5)
        layout.setColumnStretch(1, 6)

        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(int(refresh_ms))
        self.timer.timeout.connect(self.refresh)
        if provider is not None:
            self.timer.start()

    def set_provider(
        self,
        provider: Callable[[], SessionSnapshot],
        *,
        on_start: Callable[[], None] | None = None,
        on_pause: Callable[[bool], None] | None = None,
        on_stop: Callable[[], None] | None = None,
    ) -> None:
        """Show another session (the demo's online phase after its calibration block)."""
        self._provider = provider
        self._on_start, self._on_pause, self._on_stop = on_start, on_pause, on_stop
        self._last = None
        if self.pause_button.isChecked():
            self.pause_button.setChecked(False)
        if not self.timer.isActive():
            self.timer.start()

    def set_participant(self, participant) -> None:
        """Show a thumbnail of the participant's window (``None``: there is none).

        ``participant`` is an :class:`app.gui.participant.ParticipantWindow` (anything with
        ``thumbnail(width, height) -> QImage`` and ``scene.version``).
        """
        self._participant = participant
        self._participant_version = -1
        self.participant_thumb.setVisible(participant is not None)
        self._draw_participant()

    def _draw_participant(self) -> None:
        p = self._participant
        if p is None or p.scene.version == self._participant_version:
            return
        self._participant_version = p.scene.version
        img = p.thumbnail(132, 132)
        painter = QtGui.QPainter(img)
        painter.setPen(QtGui.QColor(230, 230, 230))
        painter.drawText(4, 12, "participant view")
        painter.end()
        self.participant_thumb.setPixmap(QtGui.QPixmap.fromImage(img))
        self.participant_thumb.adjustSize()

    # -- controls -------------------------------------------------------------------------
    def _start_clicked(self) -> None:
        if self._on_start is not None:
            self._on_start()

    def _pause_toggled(self, checked: bool) -> None:
        self.pause_button.setText("Resume" if checked else "Pause")
        if self._on_pause is not None:
            self._on_pause(checked)

    def _stop_clicked(self) -> None:
        if self._on_stop is not None:
            self._on_stop()

    # -- drawing ----------------------------------------------------------------------------
    def refresh(self) -> None:
        """Pull a snapshot from the provider and draw it (the timer's slot)."""
        if self._provider is None:
            return
        snap = self._provider()
        if snap is not self._last:
            self.show_snapshot(snap)

    def show_snapshot(self, snap: SessionSnapshot) -> None:
        """Draw ``snap``; cheap enough to run at 10–20 Hz.

        The grid, P(error) and IRL plots are redrawn only when a move or decision changed
        (the scope and the status line every time), to keep the GUI's share of the
        interpreter small while decoding runs in other threads.
        """
        self._last = snap
        key = (len(snap.moves), snap.decoded, snap.undecoded, len(snap.irl_t), snap.agent)
        if key != self._content_key:
            self._content_key = key
            self._draw_grid(snap)
            self._draw_perr(snap)
            if snap.irl_t:
                t = np.asarray(snap.irl_t)
                self._irl_curve.setData(np.arange(1, t.size + 1), t)
            else:
                self._irl_curve.setData([], [])
        self._draw_scope(snap)
        self._draw_status(snap)
        self._draw_participant()

    def _draw_grid(self, snap: SessionSnapshot) -> None:
        g = snap.grid
        if self._grid_key != g:
            self._grid_key = g
            xs = np.arange(g.width + 1) + g.x_min - 0.5
            ys = np.arange(g.height + 1) + g.y_min - 0.5
            seg_x, seg_y = [], []
            for x in xs:
                seg_x += [x, x]
                seg_y += [ys[0], ys[-1]]
            for y in ys:
                seg_x += [xs[0], xs[-1]]
                seg_y += [y, y]
            self._grid_lines.setData(np.array(seg_x), np.array(seg_y))
            self._start_text.setPos(*g.start)
            self._goal_text.setPos(*g.goal)
            self.grid_plot.setRange(xRange=(xs[0], xs[-1]), yRange=(ys[0], ys[-1]), padding=0.02)
        if snap.demonstration:
            demo = np.asarray(snap.demonstration, dtype=float)
            self._demo_line.setData(demo[:, 0], demo[:, 1])
        else:
            self._demo_line.setData([], [])
        xs, ys, symbols, brushes = [], [], [], []
        # Colour = the agent's posterior per pair (all decodings of it), not the last one.
        for (x, y, action), p in snap.evidence_by_state_action().items():
            (dx, dy), symbol = _ACTION_GLYPH[ACTIONS[action]]
            xs.append(x + dx)
            ys.append(y + dy)
            symbols.append(symbol)
            brushes.append(_brush(p_error_brush(None if p is None else round(p, 2))))
        # Arrays, not one dict per spot: a third of the cost of a redraw.
        self._moves_scatter.setData(
            x=xs, y=ys, symbol=symbols, brush=brushes, pen=_pen((40, 40, 40))
        )
        if snap.agent is not None:
            self._agent.setData([snap.agent[0]], [snap.agent[1]])
        else:
            self._agent.setData([], [])

    def _draw_scope(self, snap: SessionSnapshot) -> None:
        n_ch = snap.eeg.shape[0] if snap.eeg.ndim == 2 else 0
        while len(self._scope_curves) < n_ch:
            curve = pg.PlotDataItem(pen=pg.mkPen((30, 60, 140), width=1))
            label = pg.TextItem("", color=(0, 0, 0), anchor=(1, 0.5))
            self.scope_plot.addItem(curve)
            self.scope_plot.addItem(label)
            self._scope_curves.append(curve)
            self._scope_labels.append(label)
        if n_ch and snap.eeg_times.size:
            self._scope_spacing = scope_spacing(snap.eeg, self._scope_spacing)
        spacing = self._scope_spacing
        for i, (curve, label) in enumerate(
            zip(self._scope_curves, self._scope_labels, strict=True)
        ):
            if i < n_ch and snap.eeg_times.size:
                offset = -i * spacing
                rel = snap.eeg_times - snap.eeg_times[-1]
                curve.setData(rel, snap.eeg[i] + offset)
                label.setText(snap.eeg_labels[i] if i < len(snap.eeg_labels) else "")
                label.setPos(rel[0], offset)
            else:
                curve.setData([], [])
                label.setText("")
        if n_ch and snap.eeg_times.size:
            # Amplitude scale bar above the newest samples, half a trace spacing tall.
            bar = max(v for v in _NICE_UV if v <= max(spacing / 2, _NICE_UV[0]))
            bottom = spacing / 2
            self._scale_bar.setData([0.0, 0.0], [bottom, bottom + bar])
            self._scale_text.setText(f"{bar:g} µV")
            self._scale_text.setPos(0.0, bottom + bar / 2)
        else:
            self._scale_bar.setData([], [])
            self._scale_text.setText("")

    def _draw_perr(self, snap: SessionSnapshot) -> None:
        self._threshold_line.setValue(snap.threshold)
        xs, ys, symbols, brushes = [], [], [], []
        for m in snap.moves:
            if m.p_error is not None:
                xs.append(m.move_id)
                ys.append(m.p_error)
                symbols.append("o")
                if m.truth is None:
                    brushes.append(_brush((60, 110, 230, 200)))
                else:
                    brushes.append(_brush((220, 40, 40, 220) if m.truth else (40, 170, 60, 220)))
            elif m.reason is not None:
                xs.append(m.move_id)
                ys.append(0.0)
                symbols.append("x")
                brushes.append(_brush((0, 0, 0, 255)))
        self._perr_scatter.setData(x=xs, y=ys, symbol=symbols, brush=brushes)

    def _draw_status(self, snap: SessionSnapshot) -> None:
        text = f"{snap.mode} · {snap.status}"
        if snap.message:
            text += f" — {snap.message}"
        self.status_label.setText(text)
        h = snap.health
        lat = snap.decision_latency_ms
        dec = (
            f"decision latency p50 {np.percentile(lat, 50):.1f} ms, p99 "
            f"{np.percentile(lat, 99):.1f} ms"
            if lat
            else "decision latency: n/a"
        )
        acq = (
            f"acquisition latency p50 {h.latency_ms_p50:.1f} ms"
            if h.latency_ms_p50 is not None
            else ""
        )
        self.health_label.setText(
            f"EEG '{h.name}': {'connected' if h.connected else 'NOT CONNECTED'}, "
            f"{h.measured_rate:.0f} Hz (nominal {h.nominal_rate:.0f}), gaps {h.gaps}, "
            f"lost samples {h.lost_samples}" + (f", {acq}" if acq else "") + "\n"
            f"moves {len(snap.moves)}, decoded {snap.decoded}, undecoded {snap.undecoded}\n"
            f"{dec}"
            + (f"; IRL converged after {len(snap.irl_t)} iterations" if snap.irl_converged else "")
            + (f"\nmontage check: {_short(snap.montage_check)}" if snap.montage_check else "")
        )


def _short(text: str, limit: int = 100) -> str:
    """``text`` cut at a list separator before ``limit`` characters (never inside a figure)."""
    if len(text) <= limit:
        return text
    cut = max(text.rfind(", ", 0, limit), text.rfind("; ", 0, limit))
    return (text[:cut] if cut > 0 else text[:limit]) + ", …"


def scope_spacing(eeg: np.ndarray, current: float) -> float:
    """Distance between scope traces so that they never overlap.

    The largest robust peak-to-peak (0.5–99.5 percentile) of the traces, rounded up to a nice
    value; it grows at once, and shrinks only when the traces need less than half of it (so
    the scope does not jump with every blink).
    """
    lo, hi = np.percentile(eeg, [0.5, 99.5], axis=1)
    need = float(np.max(hi - lo)) * 1.1 if eeg.size else 0.0
    nice = next((v for v in _NICE_UV if v >= need), _NICE_UV[-1])
    nice = max(nice, _SCOPE_SPACING_UV)
    if nice > current or nice < current / 2:
        return nice
    return current
