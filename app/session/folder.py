"""A session's folder: never overwritten by accident, never left looking like a session.

A session folder holds one participant's recording. :class:`SessionFolder` refuses a folder
that already holds files unless the user said ``--overwrite`` (checked before anything
starts), creates the folder only when the session is about to write (its streams resolved),
and removes it again when the start fails before the first move, so no half-born folder
looks like a session. ``{time}`` in the path becomes the start time (``runs/session-{time}``
is a fresh folder per session).
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

from app.errors import UserError


def expand(path: str | Path, when: float | None = None) -> Path:
    """``path`` with ``{time}`` replaced by the local time ``YYYYmmdd-HHMMSS``."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(when))
    return Path(str(path).replace("{time}", stamp))


class SessionFolder:
    """The folder a session writes, claimed only once the session can start.

    Parameters
    ----------
    path : str or Path
        The folder (``{time}`` is expanded).
    overwrite : bool
        Allow a folder that already holds files: its content is removed at :meth:`create`.
    kind : str
        What the folder holds, for the messages (``"simulation"``: ``errp-irl simulate``).
    """

    def __init__(
        self, path: str | Path, *, overwrite: bool = False, kind: str = "session"
    ) -> None:
        self.path = expand(path)
        self.overwrite = overwrite
        self.kind = kind
        self.created = False
        self._existed = self.path.exists()
        self.check()

    def check(self) -> None:
        """Refuse a file, or a folder with files in it (without ``overwrite``)."""
        p = self.path
        if p.exists() and not p.is_dir():
            raise UserError(f"{self.kind} folder {p} is a file: choose a folder name (--out)")
        if p.is_dir() and any(p.iterdir()) and not self.overwrite:
            raise UserError(
                f"{self.kind} folder {p} already holds files (an earlier {self.kind}?): choose "
                "another --out, or pass --overwrite to replace it"
            )

    def create(self) -> Path:
        """Create the folder (emptied first with ``overwrite``); returns its path."""
        self.check()
        if self.path.is_dir() and self.overwrite:
            for child in self.path.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self.path.chmod(0o700)  # one participant's data: the owner's alone, whatever umask
        except OSError as exc:
            raise UserError(
                f"cannot create {self.kind} folder {self.path}: {exc.strerror}"
            ) from None
        self.created = True
        return self.path

    def abandon(self) -> None:
        """The session did not start: remove what :meth:`create` made."""
        if not self.created:
            return
        if self._existed:
            for child in self.path.iterdir():
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child, ignore_errors=True)
                else:
                    child.unlink(missing_ok=True)
        else:
            shutil.rmtree(self.path, ignore_errors=True)
        self.created = False
