"""The session's agent log: one JSON line per event (moves, decisions, IRL iterations, status).

Every mode keeps one (a live session, the demo, the offline simulation), with or without a
runner; the events named in :data:`PUBLISHED_EVENTS` also go out on the agent LSL stream.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from pathlib import Path
from typing import Any

from app.errors import UserError
from app.outputs import write_whole
from decoder.jsonio import to_jsonable

logger = logging.getLogger(__name__)

#: Agent events also published on the ``{prefix}-agent`` stream (and so recorded).
PUBLISHED_EVENTS = ("iteration", "status", "stop", "decoder-start")


class EventLog:
    """JSON-lines agent log, one ``os.write`` per line so a crash loses nothing already
    logged and a full disk never leaves half a line (the file is cut back to the last whole
    line, the error kept for :meth:`check`).

    Events named in :data:`PUBLISHED_EVENTS` also go out on the agent stream. Without a
    path the log holds its lines until :meth:`open` (a session writes nothing until its
    streams are resolved).
    """

    def __init__(self, path: Path | None = None, outlets: Any | None = None) -> None:
        self._fd: int | None = None
        self._held: list[bytes] = []
        self._outlets = outlets
        self._lock = threading.Lock()
        self._size = 0
        self.error: OSError | None = None
        self.lines = 0
        if path is not None:
            self.open(path)

    def open(self, path: Path) -> None:
        """Start writing to ``path`` (lines logged so far first)."""
        with self._lock:
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o640)
            held, self._held = self._held, []
            for data in held:
                self._write(data)

    def __call__(self, event: dict[str, Any]) -> None:
        line = json.dumps(to_jsonable(event), separators=(",", ":"), default=str)
        data = (line + "\n").encode("utf-8")
        with self._lock:
            if self._fd is not None:
                self._write(data)
            elif self.error is None:
                self._held.append(data)
            self.lines += 1
            if self._outlets is not None and event.get("event") in PUBLISHED_EVENTS:
                self._outlets.publish_event(event, float(event.get("time", 0.0)))
        if event.get("event") == "status":
            # Said where a headless run's operator sees it, too (the window shows it anyway).
            level = logging.WARNING if event.get("status") == "stream-lost" else logging.INFO
            logger.log(level, "session %s: %s", event.get("status"), event.get("message"))
        elif event.get("event") == "iteration":
            # A line per IRL iteration: a headless operator knows it is learning.
            sens, spec = event.get("sensitivity"), event.get("specificity")
            logger.info(
                "IRL iteration %s: t = %.3f, %s move%s%s%s",
                event.get("iteration", "?"),
                float(event.get("t", float("nan"))),
                event.get("moves", "?"),
                "" if event.get("moves") == 1 else "s",
                f", decoder estimate {sens:.2f}/{spec:.2f}" if sens is not None else "",
                ", converged" if event.get("converged") else "",
            )
        elif event.get("event") == "move" and int(event.get("move", 0)) % 10 == 9:
            logger.info("move %d shown (%s)", int(event["move"]) + 1, event.get("phase", ""))

    def _write(self, data: bytes) -> None:
        if self.error is not None or self._fd is None:
            return
        try:
            write_whole(self._fd, data, self._size)  # a full disk: cut back to whole lines
        except OSError as exc:
            self.error = exc
            return
        self._size += len(data)

    def check(self) -> None:
        """Raise the write error that stopped the log (the session polls it with the
        recorder: both are the session's record)."""
        if self.error is not None:
            raise UserError(f"agent log: {self.error.strerror}")

    def close(self) -> None:
        with self._lock:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None
