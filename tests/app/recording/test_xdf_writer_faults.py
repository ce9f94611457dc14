"""The XDF writer on a full disk and the mode of its files."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pyxdf

from app.recording.xdf_writer import FILE_MODE, XdfWriter, description_xml

WRITE_UNTIL_FULL = """
import resource, sys
import numpy as np
from app.recording.xdf_writer import XdfWriter, description_xml
resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))
w = XdfWriter(sys.argv[1])
w.add_stream(1, description_xml("x", "EEG", ["A", "B"], 100.0, "float32"))
chunks = 0
try:
    for k in range(1000):
        t = np.arange(k * 100, (k + 1) * 100) / 100.0
        w.write_numeric(1, np.full((100, 2), k, np.float32), t, "float32")
        w.flush()
        chunks += 1
except OSError as exc:
    print(chunks, exc.errno, flush=True)
w.close()
"""


def test_a_full_disk_leaves_a_readable_file_of_whole_chunks(tmp_path: Path) -> None:
    path = tmp_path / "full.xdf"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[3])}
    run = subprocess.run(
        [sys.executable, "-c", WRITE_UNTIL_FULL, str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    chunks, errno_ = map(int, run.stdout.split())
    assert errno_ == 27 and chunks > 0  # EFBIG
    assert path.stat().st_size <= 50_000
    (stream,) = pyxdf.load_xdf(str(path), dejitter_timestamps=False)[0]
    assert len(stream["time_stamps"]) == 100 * chunks  # every whole chunk, none torn
    assert stream["time_series"][-1, 0] == chunks - 1


def test_recordings_are_not_world_readable(tmp_path: Path) -> None:
    path = tmp_path / "r.xdf"
    path.write_text("older, world-readable file")
    path.chmod(0o666)
    w = XdfWriter(path)
    w.add_stream(1, description_xml("x", "EEG", ["A"], 100.0, "float32"))
    w.close()
    assert stat.S_IMODE(path.stat().st_mode) == FILE_MODE == 0o640
