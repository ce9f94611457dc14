"""Errors the app package raises for bad user input or unusable streams."""

from __future__ import annotations

import errno

from agent.errors import AgentInputError
from decoder.errors import DecoderInputError


class UserError(Exception):
    """Something the user can fix (argument, file, stream not found).

    The command line prints ``errp-irl: error: <message>`` and exits with status 2.
    """


#: Exceptions the command line reports as one line (no traceback), exit status 2.
USER_ERRORS = (UserError, AgentInputError, DecoderInputError)

#: ``OSError`` numbers that mean "the disk cannot take more" (a user can fix that).
DISK_FULL = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})


def worker_failure(what: str, exc: BaseException) -> BaseException:
    """The exception a caller raises for ``exc``, which ended a worker thread.

    A user error (bad stream, full disk) stays what it is, so the command line prints its one
    line; a bug becomes ``RuntimeError("<what> failed: ...")`` chained to the original, with
    the worker's traceback.
    """
    if isinstance(exc, USER_ERRORS):
        return exc
    if isinstance(exc, OSError) and exc.errno in DISK_FULL:
        where = f" ({exc.filename})" if exc.filename else ""
        return UserError(f"{what} failed: {exc.strerror}{where}: free some disk space")
    err = RuntimeError(f"{what} failed: {exc!r}")
    err.__cause__ = exc
    return err
