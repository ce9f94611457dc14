"""The participant's window: the grid, the agent and the goal, redrawn once per move.

What the participant sees changes the very ErrPs being decoded, so this window shows no
decoder output, no EEG and no colour that reveals the demonstrated path (unless the protocol
asks for it: ``display.show_demonstration``). It is not redrawn on a timer: each move is
painted on demand, and the move's timestamp is taken when the first frame showing it has
been presented.

Which Qt signal gives that time
-------------------------------
The window is a :class:`QQuickWindow` and the time is taken in its ``frameSwapped`` signal,
connected directly (run in the thread that emits it). With the OpenGL backend (a real X
display) Qt emits it right after ``swapBuffers`` returns: with vsync on real hardware that is
the buffer flip, without it (Xvfb, Mesa's llvmpipe) the moment the frame was handed to the
window system. With the software backend (``QT_QPA_PLATFORM=offscreen``, or
``display.graphics = "software"``) Qt emits it after the backing store was flushed to the
window system. Either way it is the last moment a program can see; what the screen adds (scan
out, panel response) is the static ``display.offset_ms`` that ``errp-irl check-display``
measures with a light sensor.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from PySide6 import QtCore, QtGui, QtQuick

from app.errors import UserError
from app.session.display import DisplayMove
from app.session.state import GridGeometry

#: Seconds ``show_move`` waits for the frame before it gives up on frame-locking that move.
PRESENT_TIMEOUT = 1.0

_BACKGROUND = QtGui.QColor(40, 40, 40)
_GRID = QtGui.QColor(110, 110, 110)
_CELL = QtGui.QColor(60, 60, 60)
_GOAL = QtGui.QColor(230, 230, 230)
_AGENT = QtGui.QColor(250, 250, 250)
_PATH = QtGui.QColor(90, 90, 130)


@dataclass(frozen=True, slots=True)
class ParticipantScene:
    """Everything the participant window draws (and nothing else can be drawn).

    Parameters
    ----------
    grid : GridGeometry
        The grid and its goal.
    agent : (x, y) or None
        Where the agent is.
    placed : bool
        The agent was put where it is (not moved there): drawn as a ring.
    paused : bool
        A break: the grid is dimmed and "pause" written over it.
    photodiode : bool or None
        State of the light-sensor patch (``None``: no patch).
    demonstration : tuple of (x, y)
        Drawn only when the protocol reveals the demonstrated path.
    version : int
        Incremented by every change (which frame shows which change).
    """

    grid: GridGeometry = field(default_factory=GridGeometry)
    agent: tuple[int, int] | None = None
    placed: bool = False
    paused: bool = False
    photodiode: bool | None = None
    demonstration: tuple[tuple[int, int], ...] = ()
    version: int = 0

    def with_move(self, move: DisplayMove) -> ParticipantScene:
        """The scene once ``move`` is shown (a placement does not toggle the patch)."""
        diode = self.photodiode
        if diode is not None and not move.placement:
            diode = not diode
        return replace(
            self,
            agent=(move.next_x, move.next_y),
            placed=move.placement,
            photodiode=diode,
            version=self.version + 1,
        )


def paint_scene(painter: QtGui.QPainter, width: float, height: float, scene: ParticipantScene):
    """Draw ``scene`` into a ``width`` × ``height`` area (the window and its thumbnail)."""
    painter.fillRect(QtCore.QRectF(0, 0, width, height), _BACKGROUND)
    g = scene.grid
    cell = min(width / (g.width + 1), height / (g.height + 1))
    x0 = (width - cell * g.width) / 2
    y0 = (height - cell * g.height) / 2

    def rect(x: int, y: int, shrink: float = 0.0) -> QtCore.QRectF:
        # Row y_min is at the bottom, as in the operator's grid.
        col, row = x - g.x_min, g.y_min + g.height - 1 - y
        return QtCore.QRectF(
            x0 + (col + shrink) * cell,
            y0 + (row + shrink) * cell,
            cell * (1 - 2 * shrink),
            cell * (1 - 2 * shrink),
        )

    painter.fillRect(QtCore.QRectF(x0, y0, cell * g.width, cell * g.height), _CELL)
    painter.setPen(QtGui.QPen(_GRID, max(1.0, cell / 40)))
    # Lines on whole pixels: one fractional position would look thicker than the others.
    for i in range(g.width + 1):
        x = round(x0 + i * cell) + 0.5
        painter.drawLine(QtCore.QLineF(x, y0, x, y0 + g.height * cell))
    for j in range(g.height + 1):
        y = round(y0 + j * cell) + 0.5
        painter.drawLine(QtCore.QLineF(x0, y, x0 + g.width * cell, y))
    if scene.demonstration:
        painter.setPen(QtCore.Qt.PenStyle.NoPen)
        painter.setBrush(_PATH)
        for x, y in scene.demonstration:
            painter.drawRect(rect(x, y, 0.08))
    # The goal is an outlined square, so the agent (a filled disc) stays visible on it.
    painter.setPen(QtGui.QPen(_GOAL, max(2.0, cell / 12)))
    painter.setBrush(QtCore.Qt.BrushStyle.NoBrush)
    painter.drawRect(rect(*g.goal, 0.1))
    painter.setPen(QtCore.Qt.PenStyle.NoPen)
    painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing, True)
    if scene.agent is not None:
        r = rect(*scene.agent, 0.2)
        if scene.placed:
            painter.setBrush(QtCore.Qt.BrushStyle.NoBrush)
            pen = QtGui.QPen(_AGENT, max(2.0, cell / 10))
            pen.setStyle(QtCore.Qt.PenStyle.DashLine)
            painter.setPen(pen)
        else:
            painter.setBrush(_AGENT)
        painter.drawEllipse(r)
    if scene.paused:
        painter.fillRect(QtCore.QRectF(0, 0, width, height), QtGui.QColor(0, 0, 0, 170))
        font = painter.font()
        font.setPixelSize(max(8, int(min(width, height) / 8)))
        painter.setFont(font)
        painter.setPen(QtGui.QColor(230, 230, 230))
        painter.drawText(
            QtCore.QRectF(0, 0, width, height), QtCore.Qt.AlignmentFlag.AlignCenter, "pause"
        )
    if scene.photodiode is not None:
        # Bottom-left corner, where a light sensor is taped; it toggles with every move.
        side = max(4.0, min(width, height) * 0.04)  # inside the grid's margin
        painter.fillRect(
            QtCore.QRectF(0, height - side, side, side),
            QtGui.QColor(255, 255, 255) if scene.photodiode else QtGui.QColor(0, 0, 0),
        )


class _SceneItem(QtQuick.QQuickPaintedItem):
    """The one item of the window; remembers which scene version it painted last."""

    def __init__(self, parent: QtQuick.QQuickItem) -> None:
        super().__init__(parent)
        self.scene = ParticipantScene()
        self.painted_version = -1

    def paint(self, painter: QtGui.QPainter) -> None:
        scene = self.scene
        paint_scene(painter, self.width(), self.height(), scene)
        self.painted_version = scene.version


class _Ticket:
    """One requested change, answered with its frame's presentation time."""

    __slots__ = ("done", "presented", "version", "wanted")

    def __init__(self, wanted: Callable[[ParticipantScene], ParticipantScene]) -> None:
        self.wanted = wanted
        self.version = -1
        self.presented: float | None = None
        self.done = threading.Event()


def choose_graphics(requested: str = "auto") -> None:
    """Pick Qt Quick's backend before the first window exists.

    ``auto`` is OpenGL on a real display and Qt's software renderer on the ``offscreen`` and
    ``minimal`` platforms (which have no OpenGL). The basic render loop renders in the GUI
    thread, so paint, swap and timestamp happen in one place, in order.
    """
    from app.gui.qt_messages import install

    if requested not in ("auto", "opengl", "software"):
        raise UserError(f"display.graphics must be auto, opengl or software, got {requested!r}")
    install()
    os.environ.setdefault("QSG_RENDER_LOOP", "basic")
    platform = os.environ.get("QT_QPA_PLATFORM", "")
    api = QtQuick.QSGRendererInterface.GraphicsApi
    if requested == "software" or (requested == "auto" and platform in ("offscreen", "minimal")):
        QtQuick.QQuickWindow.setGraphicsApi(api.Software)
    else:
        QtQuick.QQuickWindow.setGraphicsApi(api.OpenGL)


class ParticipantWindow(QtQuick.QQuickWindow):
    """The participant's window; its :meth:`port` is what the session calls.

    Parameters
    ----------
    grid : GridGeometry
        The grid to draw.
    now : callable
        The session timeline's clock (frame times are read from it).
    photodiode : bool
        Draw the light-sensor patch (bottom-left; toggles on every move).
    demonstration : sequence of (x, y)
        Cells of the demonstrated path, drawn only if given (the protocol reveals it).
    """

    def __init__(
        self,
        grid: GridGeometry,
        now: Callable[[], float],
        *,
        photodiode: bool = False,
        demonstration: tuple[tuple[int, int], ...] = (),
    ) -> None:
        super().__init__()
        self.setTitle("errp-irl participant")
        self.setColor(_BACKGROUND)
        self._now = now
        self._item = _SceneItem(self.contentItem())
        self._item.scene = ParticipantScene(
            grid=grid,
            agent=grid.start,
            photodiode=False if photodiode else None,
            demonstration=tuple(demonstration),
        )
        self.contentItem().widthChanged.connect(self._fit)
        self.contentItem().heightChanged.connect(self._fit)
        self._pending: list[_Ticket] = []
        self._lock = threading.Lock()
        #: ``(scene version, presentation time)`` of every frame that showed a new scene.
        self.frames: list[tuple[int, float]] = []
        #: Changes shown without a frame within PRESENT_TIMEOUT (window hidden or minimised).
        self.missed = 0
        # Stamped where Qt emits it (the render thread of a threaded loop), not queued.
        self.frameSwapped.connect(self._swapped, QtCore.Qt.ConnectionType.DirectConnection)
        self._requests = _Requests()
        self._requests.apply.connect(self._apply, QtCore.Qt.ConnectionType.QueuedConnection)
        self.resize(800, 800)

    # -- placing the window -------------------------------------------------------------------
    def show_on(self, screen: int | None = None, fullscreen: bool = False) -> None:
        """Show on screen ``screen`` (index into the system's screens), fullscreen or not."""
        screens = QtGui.QGuiApplication.screens()
        if screen is not None:
            if not 0 <= screen < len(screens):
                names = ", ".join(f"{i}: {s.name()}" for i, s in enumerate(screens))
                raise UserError(
                    f"--participant-screen {screen} does not exist; this machine has {names}"
                )
            self.setScreen(screens[screen])
            self.setGeometry(screens[screen].availableGeometry())
        if fullscreen:
            self.showFullScreen()
        else:
            self.show()

    def _fit(self) -> None:
        self._item.setSize(self.contentItem().size())

    # -- what the session calls (any thread) --------------------------------------------------
    def use_clock(self, now: Callable[[], float]) -> None:
        """Read frame times from this clock (the session's timeline; ``--fast`` runs faster)."""
        self._now = now

    @property
    def agent_cell(self) -> tuple[int, int] | None:
        """Where the agent is shown now."""
        return self._item.scene.agent

    @property
    def scene(self) -> ParticipantScene:
        """The scene shown now (or being presented)."""
        return self._item.scene

    def show_move(self, move: DisplayMove) -> float:
        """Show ``move``; return the timeline time of the first frame that shows it."""
        return self._present(lambda scene: scene.with_move(move))

    def show_pause(self, paused: bool) -> float:
        """Show or end the break screen; return its frame's presentation time."""
        return self._present(lambda scene: replace(scene, paused=paused, version=scene.version + 1))

    def stage_move(self, move: DisplayMove) -> int:
        """Change the scene without asking for a frame; return its version.

        This is how a timer-driven view works (the next timer tick draws it): kept to
        measure that against :meth:`show_move` (``bench/bench_display.py``).
        """
        scene = self._item.scene.with_move(move)
        self._item.scene = scene
        return scene.version

    def request_frame(self) -> None:
        """Redraw the current scene (GUI thread; a timer's slot in the timer-driven model)."""
        self._item.update()

    def _present(self, change: Callable[[ParticipantScene], ParticipantScene]) -> float:
        ticket = _Ticket(change)
        app = QtGui.QGuiApplication.instance()
        if QtCore.QThread.currentThread() is self.thread():
            # The session steps in the GUI thread: let Qt render until the frame is out.
            self._apply(ticket)
            end = time.perf_counter() + PRESENT_TIMEOUT
            while not ticket.done.is_set() and time.perf_counter() < end:
                app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 5)
        else:
            self._requests.apply.emit(ticket)
            ticket.done.wait(PRESENT_TIMEOUT)
        with self._lock:
            if ticket.presented is None:
                # Not exposed (hidden, minimised): the move is shown "now", not frame-locked.
                self.missed += 1
                if ticket in self._pending:
                    self._pending.remove(ticket)
                return self._now()
            return ticket.presented

    # -- GUI thread ---------------------------------------------------------------------------
    def _apply(self, ticket: _Ticket) -> None:
        scene = ticket.wanted(self._item.scene)
        ticket.version = scene.version
        with self._lock:
            self._pending.append(ticket)
        self._item.scene = scene
        self._item.update()

    def _swapped(self) -> None:
        t = self._now()
        version = self._item.painted_version
        with self._lock:
            if self.frames and self.frames[-1][0] == version:
                return  # a repeated frame (expose, resize) shows nothing new
            self.frames.append((version, t))
            done = [k for k in self._pending if k.version <= version]
            for k in done:
                self._pending.remove(k)
                k.presented = t
                k.done.set()

    def close_for_good(self) -> None:
        """Close and release the window (its render loop must go before the application)."""
        self.close()
        self.destroy()

    def thumbnail(self, width: int, height: int) -> QtGui.QImage:
        """What the participant sees now, painted at ``width`` × ``height`` for the operator."""
        img = QtGui.QImage(width, height, QtGui.QImage.Format.Format_RGB32)
        painter = QtGui.QPainter(img)
        try:
            paint_scene(painter, width, height, self._item.scene)
        finally:
            painter.end()
        return img


class _Requests(QtCore.QObject):
    """Carries changes from the session's thread to the GUI thread (a queued signal)."""

    apply = QtCore.Signal(object)


def open_participant(
    display, grid: GridGeometry, demonstration: tuple[tuple[int, int], ...] = ()
) -> ParticipantWindow:
    """The participant window a session's ``[display]`` config asks for, shown.

    Parameters
    ----------
    display : app.config.DisplayConfig
        ``screen`` (-1: windowed), ``photodiode``, ``show_demonstration``, ``graphics``.
    grid : GridGeometry
        The gridworld.
    demonstration : tuple of (x, y)
        The demonstrated path (drawn only with ``show_demonstration``).
    """
    import pylsl

    choose_graphics(display.graphics)
    window = ParticipantWindow(
        grid,
        pylsl.local_clock,  # the session sets its own timeline with use_clock
        photodiode=display.photodiode,
        demonstration=demonstration if display.show_demonstration else (),
    )
    screen = display.screen if display.screen >= 0 else None
    window.show_on(screen, fullscreen=screen is not None)
    return window
