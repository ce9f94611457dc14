"""Output files that belong together are written all at once, or not at all.

A calibration writes ``MODEL``, ``MODEL.json`` and ``MODEL.png``; a model without its JSON
(cut by Ctrl-C, SIGTERM or a full disk) would be a file nobody can trust. :func:`staged`
writes them in a hidden folder beside their destination and moves them into place together
at the end; on any failure the destination keeps what it had before.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from app import signals


@contextlib.contextmanager
def staged(*finals: str | Path) -> Iterator[list[Path]]:
    """Yield staging paths for ``finals``; on success move each into place.

    The staging paths have the final names (a writer that checks the suffix is content) in a
    hidden folder of the first destination's folder (same file system: ``os.replace`` is
    atomic per file). A file the block did not write is left alone at its destination.
    A signal while the files move is held until all of them are in place.
    """
    dests = [Path(f) for f in finals]
    folder = dests[0].parent
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dests[0].name}.", dir=folder))
    try:
        paths = [tmp / d.name for d in dests]
        yield paths
        with signals.deferred():
            for path, dest in zip(paths, dests, strict=True):
                if path.exists():
                    os.replace(path, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


#: Bits the umask always clears while a command runs: whatever the caller's umask, what a
#: command writes (a participant's session folder, summary, figures, model, BIDS export) is
#: owner-only, folders 0700 and files 0600; recordings are then made 0640 on purpose
#: (:data:`app.recording.xdf_writer.FILE_MODE`).
PRIVATE_UMASK = 0o077


@contextlib.contextmanager
def private_files() -> Iterator[None]:
    """Create files owner-only inside the block (the process umask, restored after it)."""
    old = os.umask(0)
    os.umask(old | PRIVATE_UMASK)
    try:
        yield
    finally:
        os.umask(old)


def write_whole(fd: int, data: bytes, size: int) -> None:
    """Append ``data`` to the file ``fd`` whose good content is ``size`` bytes long.

    ``os.write`` may write less than asked when a disk fills up; on a write error the file is
    cut back to ``size`` (its last whole record: an XDF chunk, a JSON line), so it stays
    readable, and the error is raised.
    """
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(fd, view) :]
    except OSError:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, size)
        raise
