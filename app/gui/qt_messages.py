"""Keep Qt's harmless platform chatter off the operator's terminal.

The ``offscreen`` platform (headless runs, CI) says "This plugin does not support
propagateSizeHints()" for every window it shows, which reads like an error and is not one.
Every other Qt message still reaches stderr, in Qt's own format.
"""

from __future__ import annotations

import sys

from PySide6 import QtCore

#: Substrings of Qt messages that are known to be harmless in normal runs.
HARMLESS = ("does not support propagateSizeHints()",)

_installed = {"done": False}


def _handler(mode: QtCore.QtMsgType, context: QtCore.QMessageLogContext, message: str) -> None:
    if any(text in message for text in HARMLESS):
        return
    print(message, file=sys.stderr, flush=True)


def install() -> None:
    """Install the filter once per process (before the first window)."""
    if not _installed["done"]:
        QtCore.qInstallMessageHandler(_handler)
        _installed["done"] = True
