"""An LSL outlet that can also hand its samples to this process's recorder.

Every stream a session publishes goes out on LSL (LabRecorder and other tools hear it); the
session's own recorder gets the same samples by a direct call (:meth:`Outlet.tap`), because a
process never opens an inlet on a stream it publishes itself.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import pylsl


class Tap(Protocol):
    """Where a tapped outlet's samples also go (:class:`app.recording.recorder.LocalStream`)."""

    def push(self, values: Any, timestamps: Any) -> None: ...


class Outlet:
    """A :class:`pylsl.StreamOutlet` whose pushes can be tapped.

    Parameters
    ----------
    info : pylsl.StreamInfo
        The stream (see :mod:`app.streams.info`).
    **kwargs
        ``chunk_size``, ``max_buffered`` of :class:`pylsl.StreamOutlet`.
    """

    def __init__(self, info: pylsl.StreamInfo, **kwargs: int) -> None:
        self._outlet = pylsl.StreamOutlet(info, **kwargs)
        self.info = self._outlet.get_info()  # the full description (hostname, uid...)
        self.name = self.info.name()
        self._taps: list[Tap] = []

    def tap(self, recorder: Any) -> None:
        """Also write every later sample into ``recorder`` (``Recorder.add_local``)."""
        self._taps.append(recorder.add_local(self.info))

    def untap(self) -> None:
        self._taps = []

    def push_sample(self, sample: list, timestamp: float) -> None:
        self._outlet.push_sample(sample, timestamp)
        for tap in self._taps:
            tap.push([sample], [timestamp])

    def push_chunk(self, data: np.ndarray, timestamps: np.ndarray) -> None:
        """Regular samples ``(n, n_channels)`` stamped ``timestamps`` (the last one is sent;
        LSL spaces the others by the nominal rate)."""
        self._outlet.push_chunk(data, float(timestamps[-1]))
        for tap in self._taps:
            tap.push(data, timestamps)

    def wait_for_consumers(self, timeout: float) -> bool:
        return bool(self._outlet.wait_for_consumers(timeout))

    def have_consumers(self) -> bool:
        return bool(self._outlet.have_consumers())
