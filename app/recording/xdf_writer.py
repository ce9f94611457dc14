"""An incremental XDF 1.0 writer (the LabRecorder file format) that survives SIGKILL.

Format (https://github.com/sccn/xdf/wiki/Specifications): the magic ``XDF:`` and a sequence
of chunks ``[NumLengthBytes][Length][Tag u16][Content]``. Tags: 1 file header (XML),
2 stream header (stream id + the stream's LSL XML), 3 samples, 4 clock offset, 5 boundary,
6 stream footer.

Crash safety: chunks are built in memory and :meth:`XdfWriter.flush` hands everything to the
kernel in one ``os.write`` call, so the file on disk always ends on a chunk boundary: a
process killed between flushes loses only the unflushed samples and the file stays readable
(pyxdf tolerates a missing footer). A write that fails (full disk, file-size limit) is cut
back to the last whole chunk, so the file stays readable then too. Boundary chunks every few
seconds let readers resync after damage from elsewhere.
"""

from __future__ import annotations

import os
import stat
import struct
import time
from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from app.outputs import write_whole

MAGIC = b"XDF:"
TAG_FILE_HEADER, TAG_STREAM_HEADER, TAG_SAMPLES = 1, 2, 3
TAG_CLOCK_OFFSET, TAG_BOUNDARY, TAG_STREAM_FOOTER = 4, 5, 6
#: Recordings hold a participant's EEG: owner read/write, the lab's group read, others nothing.
FILE_MODE = 0o640
#: Fixed UUID of boundary chunks (XDF specification).
BOUNDARY_UUID = bytes.fromhex("43A546DCCBF5410FB30ED5467383CBE4")

#: numpy little-endian dtype of each LSL channel format.
NUMERIC_FORMATS = {
    "float32": "<f4",
    "double64": "<f8",
    "int8": "<i1",
    "int16": "<i2",
    "int32": "<i4",
    "int64": "<i8",
}


def varlen(n: int) -> bytes:
    """XDF variable-length integer."""
    if n < 0:
        raise ValueError("negative length")
    if n <= 0xFF:
        return b"\x01" + struct.pack("<B", n)
    if n <= 0xFFFFFFFF:
        return b"\x04" + struct.pack("<I", n)
    return b"\x08" + struct.pack("<Q", n)


def chunk(tag: int, content: bytes) -> bytes:
    """One chunk: length (of tag + content), tag, content."""
    return varlen(len(content) + 2) + struct.pack("<H", tag) + content


def encode_numeric_samples(
    stream_id: int, values: np.ndarray, timestamps: np.ndarray, channel_format: str
) -> bytes:
    """Content of a samples chunk for a numeric stream, shape (n_samples, n_channels)."""
    n, n_ch = values.shape
    rec = np.dtype([("n", "u1"), ("ts", "<f8"), ("v", NUMERIC_FORMATS[channel_format], (n_ch,))])
    buf = np.empty(n, dtype=rec)
    buf["n"] = 8
    buf["ts"] = timestamps
    buf["v"] = values
    return struct.pack("<I", stream_id) + varlen(n) + buf.tobytes()


def encode_string_samples(
    stream_id: int, values: Sequence[Sequence[str]], timestamps: Sequence[float]
) -> bytes:
    """Content of a samples chunk for a string stream (one list of strings per sample)."""
    parts = [struct.pack("<I", stream_id), varlen(len(timestamps))]
    for sample, ts in zip(values, timestamps, strict=True):
        parts.append(b"\x08" + struct.pack("<d", ts))
        for v in sample:
            b = v.encode("utf-8") if isinstance(v, str) else bytes(v)
            parts.append(varlen(len(b)) + b)
    return b"".join(parts)


class XdfWriter:
    """Write an XDF file chunk by chunk.

    Parameters
    ----------
    path : str or Path
        File to create (overwritten), mode :data:`FILE_MODE` (``0o640``).
    boundary_interval : float
        Seconds between boundary chunks.
    header_extra : str
        XML elements added to the file header's ``<info>`` (a session's list of its streams,
        :mod:`decoder.session_streams`).
    """

    def __init__(
        self, path: str | Path, boundary_interval: float = 5.0, header_extra: str = ""
    ) -> None:
        self.path = Path(path)
        # O_NOFOLLOW: a symbolic link in the file's place is refused (ELOOP), never written
        # through into whatever it points at.
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW
        self._fd = os.open(self.path, flags, FILE_MODE)
        if stat.S_ISREG(os.fstat(self._fd).st_mode):  # never a device (/dev/full...)
            os.fchmod(self._fd, FILE_MODE)  # also when the file existed, whatever the umask
        self._pending = bytearray()
        self._boundary_interval = boundary_interval
        self._last_boundary = time.monotonic()
        self.bytes_written = 0  # on disk, always a whole number of chunks
        self.failed: OSError | None = None  # the write error that ended this file
        header = (
            '<?xml version="1.0"?><info><version>1.0</version>'
            f"<datetime>{time.strftime('%Y-%m-%dT%H:%M:%S%z')}</datetime>"
            f"<writer>errp-irl</writer>{header_extra}</info>"
        )
        self._pending += MAGIC + chunk(TAG_FILE_HEADER, header.encode())
        self.flush()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._fd < 0

    def add_stream(self, stream_id: int, info_xml: str) -> None:
        """Stream header: the stream's LSL XML description (``StreamInfo.as_xml()``)."""
        content = struct.pack("<I", stream_id) + info_xml.encode("utf-8")
        self._pending += chunk(TAG_STREAM_HEADER, content)

    def write_numeric(
        self, stream_id: int, values: np.ndarray, timestamps: np.ndarray, channel_format: str
    ) -> None:
        """Samples of a numeric stream, ``values`` shape (n_samples, n_channels)."""
        if len(timestamps):
            content = encode_numeric_samples(stream_id, values, timestamps, channel_format)
            self._pending += chunk(TAG_SAMPLES, content)

    def write_strings(
        self, stream_id: int, values: Sequence[Sequence[str]], timestamps: Sequence[float]
    ) -> None:
        """Samples of a string stream."""
        if len(timestamps):
            self._pending += chunk(
                TAG_SAMPLES, encode_string_samples(stream_id, values, timestamps)
            )

    def write_clock_offset(self, stream_id: int, collection_time: float, offset: float) -> None:
        """A clock offset measurement (``inlet.time_correction()`` at ``collection_time``)."""
        content = struct.pack("<Idd", stream_id, collection_time, offset)
        self._pending += chunk(TAG_CLOCK_OFFSET, content)

    def write_footer(
        self,
        stream_id: int,
        first_timestamp: float,
        last_timestamp: float,
        sample_count: int,
        offsets: Sequence[tuple[float, float]] = (),
    ) -> None:
        """Stream footer with the summary LabRecorder writes."""
        offs = "".join(
            f"<offset><time>{t!r}</time><value>{v!r}</value></offset>" for t, v in offsets
        )
        xml = (
            '<?xml version="1.0"?><info>'
            f"<first_timestamp>{first_timestamp!r}</first_timestamp>"
            f"<last_timestamp>{last_timestamp!r}</last_timestamp>"
            f"<sample_count>{int(sample_count)}</sample_count>"
            f"<clock_offsets>{offs}</clock_offsets></info>"
        )
        self._pending += chunk(TAG_STREAM_FOOTER, struct.pack("<I", stream_id) + xml.encode())

    def flush(self) -> int:
        """Write every pending chunk with one system call; return the bytes written."""
        if self._fd < 0:
            raise ValueError(f"{self.path} is closed")
        now = time.monotonic()
        if self._pending and now - self._last_boundary >= self._boundary_interval:
            self._pending += chunk(TAG_BOUNDARY, BOUNDARY_UUID)
            self._last_boundary = now
        if self.failed is not None:
            raise self.failed
        data = bytes(self._pending)
        self._pending.clear()
        try:
            write_whole(self._fd, data, self.bytes_written)
        except OSError as exc:
            # A full disk or a file-size limit: the file was cut back to its last whole
            # chunk, so it stays readable; further writes are refused.
            self.failed = exc
            raise
        self.bytes_written += len(data)
        return len(data)

    def close(self) -> None:
        """Flush, sync to disk and close (after a failed write: just close)."""
        if self._fd < 0:
            return
        try:
            if self.failed is None:
                self.flush()
                os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = -1


def description_xml(
    name: str,
    stype: str,
    ch_names: Sequence[str],
    sfreq: float,
    channel_format: str,
    source_id: str = "",
    units: str | Sequence[str] = "microvolts",
) -> str:
    """A stream header for data that did not come from LSL (same shape as LSL's XML)."""
    n = len(ch_names)
    units_l = [units] * n if isinstance(units, str) else list(units)
    chans = "".join(
        f"<channel><label>{escape(c)}</label><unit>{escape(u)}</unit>"
        f"<type>{escape(stype)}</type></channel>"
        for c, u in zip(ch_names, units_l, strict=True)
    )
    return (
        '<?xml version="1.0"?><info>'
        f"<name>{escape(name)}</name><type>{escape(stype)}</type>"
        f"<channel_count>{n}</channel_count><nominal_srate>{sfreq!r}</nominal_srate>"
        f"<channel_format>{channel_format}</channel_format>"
        f"<source_id>{escape(source_id)}</source_id>"
        f"<desc><channels>{chans}</channels></desc></info>"
    )
