"""The fault table: every case the fault-injection suite runs, one :class:`Fault` a row.

Groups: bad config values and flags, bad files, a full disk (a file-size limit on the
command), signals (SIGINT/SIGTERM once the command runs), bad streams (a stream coming back
with another shape, junk move markers, a source that exits). Expected exit statuses: 2 for a
user error (one line), 128 + signal for a stop by signal.
"""

from __future__ import annotations

import atexit
import fcntl
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import psutil
import pylsl
from harness import SHARED_DATA, SIGINT, SIGTERM, Context, Fault, Outcome

#: A synthetic calibration recording the row's setup writes (:func:`calibration_fif`): the
#: rows are about the commands' failure paths, not about real data.
CAL = "cal_raw.fif"
ONE_LINE = r"^errp-irl \S+: error: .*"


# -- fixtures --------------------------------------------------------------------------------
def session_config(section: str, key: str, value: str) -> str:
    """A session TOML with one bad value (and a short resolve timeout, so no case waits)."""
    tables: dict[str, dict[str, str]] = {
        "": {},
        "streams": {"resolve_timeout": "1.0", "eeg": '"{uid}-none"', "prefix": '"{uid}"'},
    }
    tables.setdefault(section, {})[key] = value
    lines = [f"{k} = {v}" for k, v in tables.pop("").items()]
    for name, items in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {v}" for k, v in items.items()]
    return "\n".join(lines) + "\n"


#: A short live session of the uid's streams: half a second of lead-in, and the session-start
#: montage check at its 2 s minimum (the product's 10 s default would be most of every row).
LIVE_SESSION = """\
[streams]
prefix = "{uid}"
eeg = "{uid}-eeg"
resolve_timeout = 8.0
[pacing]
lead_in = 0.5
[check]
seconds = 2
"""


def small_xdf(ctx: Context, name: str = "small.xdf", marker: str = "m") -> None:
    """A 3 s, 4-channel 100 Hz XDF with a marker stream, written by the project's writer."""
    from app.recording.xdf_writer import XdfWriter, description_xml

    w = XdfWriter(ctx.tmp / name)
    w.add_stream(1, description_xml(f"{ctx.uid}-x", "EEG", list("ABCD"), 100.0, "float32"))
    w.add_stream(2, description_xml(f"{ctx.uid}-m", "Markers", ["m"], 0.0, "string"))
    w.write_strings(2, [[marker]], [1001.0])
    for k in range(3):  # three chunks of 1 s
        t = np.arange(k * 100, (k + 1) * 100) / 100.0 + 1000.0
        w.write_numeric(1, np.zeros((100, 4), np.float32), t, "float32")
        w.flush()
    w.close()


def made_once(ctx: Context, name: str, make: Callable[[Path], None]) -> Path:
    """A folder of files ``make(folder)`` writes once, for every row that needs them.

    The same seed gives the same files, so they are made once per test run: under
    pytest-xdist in a folder the run's workers share (pytest's base temporary folder, which
    pytest cleans up), the first worker making them while the others wait on a lock; else
    once per process.
    """
    key = f"{name}-{hashlib.sha1(str(ctx.tree).encode()).hexdigest()[:10]}"
    if key in _MADE:
        return _MADE[key]
    if os.environ.get("PYTEST_XDIST_WORKER"):
        # tmp_path is <run's base temp>/popen-gwN/<test>: the first is shared by the workers
        shared = ctx.tmp.parent.parent / "fault-setups"
        shared.mkdir(exist_ok=True)
        folder = shared / key
        with (shared / f"{key}.lock").open("w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not (shared / f"{key}.done").exists():
                shutil.rmtree(folder, ignore_errors=True)
                folder.mkdir()
                make(folder)
                (shared / f"{key}.done").touch()
    else:
        folder = Path(tempfile.mkdtemp(prefix=f"{name}-"))
        atexit.register(shutil.rmtree, folder, True)
        make(folder)
    _MADE[key] = folder
    return folder


#: Folders :func:`made_once` made or found in this process, by name and tree.
_MADE: dict[str, Path] = {}


def copy_into(folder: Path, ctx: Context) -> None:
    """Copy the files of ``folder`` into the row's folder."""
    for item in folder.iterdir():
        shutil.copy2(item, ctx.tmp / item.name)


def calibration_fif(ctx: Context) -> None:
    """Setup: 150 s of 16-channel 128 Hz synthetic EEG with "error"/"correct" annotations,
    written as FIF (:data:`CAL`), so no row needs the real recordings beside the checkout."""

    def make(folder: Path) -> None:
        from app.synth.signal import simulate_calibration_raw

        raw = simulate_calibration_raw(
            150.0, np.random.default_rng(5), n_channels=16, sfreq=128.0, error_rate=0.3
        )
        raw.save(folder / CAL, verbose="error")

    copy_into(made_once(ctx, "calibration-fif", make), ctx)


def quick_model(ctx: Context, sfreq: float = 512.0) -> None:
    """Setup: ``m.skops`` (and ``model_raw.fif``), an LDA model calibrated on synthetic
    16-channel EEG at ``sfreq`` (the channels and rate of ``synth --channels 16``).

    Calibrated once per test run, tree and rate (:func:`made_once`; a calibration is most of
    such a row) and copied into every row that needs it.
    """
    folder = made_once(
        ctx, f"quick-model-{sfreq:g}", lambda f: _calibrate_quick_model(ctx, f, sfreq)
    )
    copy_into(folder, ctx)


def _calibrate_quick_model(ctx: Context, folder: Path, sfreq: float) -> None:
    # The ``calibrate`` command's own parser and run, in this process: the model is the rows'
    # fixture, and a child process would pay the decoder's imports again (~3 CPU-s).
    from app.cli import build_parser
    from app.commands import calibrate as calibrate_command
    from app.synth.signal import simulate_calibration_raw

    raw = simulate_calibration_raw(
        120.0, np.random.default_rng(6), n_channels=16, sfreq=sfreq, error_rate=0.3
    )
    raw.save(folder / "model_raw.fif", verbose="error")
    argv = ["calibrate", str(folder / "model_raw.fif"), "--error-marker", "error"]
    argv += ["--correct-marker", "correct", "--out", str(folder / "m.skops")]
    argv += ["--classifier", "lda", "--permutations", "0", "--quiet"]
    calibrate_command.run(build_parser("calibrate").parse_args(argv))


def eeg_xdf(name: str, stamps, sfreq: float = 512.0):
    """Setup: an XDF of 8-channel EEG declaring ``sfreq`` with timestamps ``stamps(n)`` for
    its ``n`` samples, and "error"/"correct" markers every 1.5 s."""

    def setup(ctx: Context) -> None:
        from app.recording.xdf_writer import XdfWriter, description_xml

        n = int(40 * sfreq)
        ts = np.asarray(stamps(n), dtype=np.float64)
        w = XdfWriter(ctx.tmp / name)
        labels = ["Fz", "FCz", "Cz", "CPz", "Pz", "Oz", "C3", "C4"]
        w.add_stream(1, description_xml(f"{ctx.uid}-x", "EEG", labels, sfreq, "float32"))
        w.add_stream(2, description_xml(f"{ctx.uid}-m", "Markers", ["m"], 0.0, "string"))
        data = np.random.default_rng(0).normal(0, 10, (n, len(labels))).astype(np.float32)
        w.write_numeric(1, data, ts, "float32")
        marks = np.arange(1.0, 39.0, 1.5)
        texts = [["error" if k % 4 == 0 else "correct"] for k in range(marks.size)]
        w.write_strings(2, texts, list(ts[(marks * sfreq).astype(int)]))
        w.close()

    return setup


def tampered_model(kind: str):
    """Setup: :func:`quick_model`, then its bundle rewritten with a recomputed checksum (as a
    careless tool or an attacker could): ``"twice"`` lists FCz twice, ``"unfitted"`` holds an
    unfitted SVC, ``"foreign"`` a classifier fitted on 5 features (another model's)."""

    def setup(ctx: Context) -> None:
        import skops.io as sio
        from sklearn.linear_model import LogisticRegression
        from sklearn.svm import SVC

        from decoder import persistence

        quick_model(ctx)
        path = ctx.tmp / "m.skops"
        bundle = sio.load(path, trusted=[])
        meta, inner = json.loads(bundle["metadata"]), bundle["pipeline"]
        if kind == "twice":
            meta["ch_names"][1] = "FCz"
            meta["ch_names"][2] = "FCz"
        elif kind == "unfitted":
            inner = sio.dumps(SVC(probability=True))
        else:
            rng = np.random.default_rng(0)
            clf = LogisticRegression().fit(rng.normal(size=(20, 5)), np.arange(20) % 2)
            inner = sio.dumps(clf)
        text = json.dumps(meta, sort_keys=True, allow_nan=True)
        bundle.update(metadata=text, pipeline=inner, sha256=persistence._digest(text, inner))
        sio.dump(bundle, path)

    return setup


def session_xdf(name: str, errp_channels: int = 2, nan_id: bool = False, tz: str = ""):
    """Setup: a session-like XDF (16-channel 512 Hz synthetic-subject EEG, 8 moves on a
    ``-moves`` stream, their decisions on an ``ErrP`` stream of ``errp_channels`` channels,
    one with a NaN move id when ``nan_id``); ``tz`` rewrites the header's UTC offset (a file
    recorded with another ``TZ``)."""

    def setup(ctx: Context) -> None:
        from app.recording.xdf_writer import XdfWriter, description_xml
        from app.streams.markers import MoveMarker, format_move
        from app.synth.signal import channel_names

        labels = channel_names(16)
        n = 20 * 512
        ts = 1000.0 + np.arange(n) / 512.0
        w = XdfWriter(ctx.tmp / name)
        w.add_stream(1, description_xml(f"{ctx.uid}-eeg", "EEG", labels, 512.0, "float32"))
        w.add_stream(2, description_xml(f"{ctx.uid}-moves", "Markers", ["m"], 0.0, "string"))
        chans = [f"c{k}" for k in range(errp_channels)]
        w.add_stream(3, description_xml(f"{ctx.uid}-errp", "ErrP", chans, 0.0, "double64"))
        data = np.random.default_rng(0).normal(0, 10, (n, 16)).astype(np.float32)
        w.write_numeric(1, data, ts, "float32")
        times = 1002.0 + 2.0 * np.arange(8)
        moves = [[format_move(MoveMarker(k, 4 + k, 0, 0, k))] for k in range(8)]
        w.write_strings(2, moves, list(times))
        rows = np.zeros((8, errp_channels))
        rows[:, 0] = np.arange(8)
        rows[:, 1:] = 0.3
        if nan_id:
            rows[3, 0] = np.nan
        w.write_numeric(3, rows, times + 0.9, "double64")
        w.close()
        if tz:
            raw = (ctx.tmp / name).read_bytes()
            stamp = re.search(rb"<datetime>[^<]*([+-]\d{4})</datetime>", raw)
            assert stamp is not None and len(tz) == 5
            (ctx.tmp / name).write_bytes(raw.replace(stamp.group(1), tz.encode(), 1))

    return setup


def odd_xdf(name: str, rate: float, n_channels: int):
    """Setup: an XDF whose EEG stream declares ``rate`` Hz and has ``n_channels`` channels."""

    def setup(ctx: Context) -> None:
        from app.recording.xdf_writer import XdfWriter, description_xml

        w = XdfWriter(ctx.tmp / name)
        labels = list("ABCD")[:n_channels]
        w.add_stream(1, description_xml(f"{ctx.uid}-x", "EEG", labels, rate, "float32"))
        w.add_stream(2, description_xml(f"{ctx.uid}-m", "Markers", ["m"], 0.0, "string"))
        w.write_strings(2, [["error"]], [1001.0])
        t = np.arange(1024) / 512.0 + 1000.0
        w.write_numeric(1, np.zeros((1024, n_channels), np.float32), t, "float32")
        w.close()

    return setup


def zero_channel_source(ctx: Context) -> None:
    """Setup: an EEG outlet with no channels, under the session's EEG name."""
    name = f"{ctx.uid}-eeg"
    outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "EEG", 0, 512.0, "float32", name))
    ctx.notes["outlet"] = outlet
    if not pylsl.resolve_byprop("name", name, minimum=1, timeout=20):
        raise RuntimeError("0-channel source did not appear")


def bids_written(ctx: Context, out: Outcome) -> str | None:
    found = list((ctx.tmp / "bids").rglob("*_eeg.edf"))
    return None if found else "no EEG file in the BIDS folder"


def no_folder(name: str):
    def check(ctx: Context, out: Outcome) -> str | None:
        path = ctx.tmp / name
        return f"left {name}/ behind" if path.exists() else None

    return check


def together(*names: str):
    """Files that must exist all together or not at all (a model and its JSON)."""

    def check(ctx: Context, out: Outcome) -> str | None:
        there = [n for n in names if (ctx.tmp / n).exists()]
        if there and len(there) != len(names):
            return f"only {', '.join(there)} of {', '.join(names)} written"
        return None

    return check


def read_xdf(path):
    import pyxdf

    streams, _ = pyxdf.load_xdf(str(path), dejitter_timestamps=False)
    return streams


def recorded_counts(out: Outcome) -> dict[str, int]:
    """Sample counts the record command says it wrote (its ``wrote FILE (a: N, ...)`` line)."""
    m = re.search(r"wrote \S+ \((.*)\)", out.stderr)
    if not m or m.group(1) == "no samples":
        return {}
    counts = {}
    for part in m.group(1).split(", "):
        name, _, n = part.partition(": ")
        counts[name] = int(n.split()[0])
    return counts


def xdf_holds_what_was_recorded(name: str, *, want_footers: bool = True):
    """The XDF reads back with every sample the recorder reported, footers included."""

    def check(ctx: Context, out: Outcome) -> str | None:
        path = ctx.tmp / name
        if not path.exists():
            return f"no {name}"
        try:
            streams = read_xdf(path)
        except Exception as exc:
            return f"{name} unreadable ({type(exc).__name__})"
        said = recorded_counts(out)
        got = {s["info"]["name"][0]: len(s["time_stamps"]) for s in streams}
        short = [f"{k}: {got.get(k, 0)} of {n}" for k, n in said.items() if got.get(k, 0) != n]
        if short:
            return "read back " + ", ".join(short)
        if want_footers and not all("footer" in s for s in streams if len(s["time_stamps"])):
            return "no stream footers"
        if not said and not got:
            return "nothing recorded"
        return None

    return check


def disk_full_check(name: str):
    """After a write failure: the file is readable and holds samples with sane timestamps."""

    def check(ctx: Context, out: Outcome) -> str | None:
        path = ctx.tmp / name
        if not path.exists():
            return f"no {name}"
        try:
            streams = read_xdf(path)
        except Exception as exc:
            return f"{name} unreadable ({type(exc).__name__})"
        n = sum(len(s["time_stamps"]) for s in streams)
        if n == 0:
            return f"{name} holds no sample"
        ts = np.concatenate([np.asarray(s["time_stamps"], float) for s in streams])
        if not np.all(np.isfinite(ts)) or np.ptp(ts) > 3600:
            return "timestamps garbled"
        return None

    return check


def synth_source(name: str = "{uid}-eeg", **kwargs):
    """Setup: an open-loop synthetic EEG source beside the command, visible before it starts
    (``kwargs``: :class:`~app.synth.subject.SyntheticSubject`'s, e.g. ``n_channels=16``)."""

    def setup(ctx: Context) -> None:
        stream = name.format(uid=ctx.uid)
        ctx.synth(stream, seed=1, open_loop=True, **kwargs)
        wait_for(ctx, None, stream)

    return setup


def wait_for(ctx: Context, proc: subprocess.Popen | None, stream: str, n: int = 1) -> None:
    """Wait until ``n`` streams called ``stream`` are visible (a background source's: the
    process ``proc``, or None for sources in this process)."""
    if len(pylsl.resolve_byprop("name", stream, minimum=n, timeout=40)) < n:
        if proc is None:
            raise RuntimeError(f"{stream} did not appear")
        state = f"exited {proc.poll()}" if proc.poll() is not None else "still running"
        raise RuntimeError(f"{stream} did not appear ({state}): {ctx.stderr_of(proc)[-300:]}")


def source_that_ends(seconds: float = 2.0):
    """Setup: a 250 Hz EEG outlet (a sample counter in its last channel) that, once the
    command has connected to it, streams ``seconds`` and ends: it cannot end before the
    command hears it, however long the command takes to start."""

    def setup(ctx: Context) -> None:
        name = f"{ctx.uid}-eeg"

        def run() -> None:
            outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "EEG", 5, 250.0, "float32", name))
            if not outlet.wait_for_consumers(40):
                return
            n, t0 = int(250 * seconds), pylsl.local_clock()
            for k in range(0, n, 25):
                chunk = np.zeros((25, 5), np.float32)
                chunk[:, -1] = np.arange(k, k + 25)
                outlet.push_chunk(chunk, list(t0 + np.arange(k, k + 25) / 250.0))
                time.sleep(0.1)
            ctx.notes["pushed"] = n
            time.sleep(0.5)  # the recorder pulls the last chunk before the outlet goes

        th = threading.Thread(target=run, daemon=True)
        th.start()
        ctx.notes["thread"] = th

    return setup


def pushed_all_recorded(name: str):
    """The recording holds every sample :func:`source_that_ends` pushed, in order."""

    def check(ctx: Context, out: Outcome) -> str | None:
        ctx.notes["thread"].join(15)
        pushed = ctx.notes.get("pushed")
        if pushed is None:
            return "the source never heard the command"
        (eeg,) = [s for s in read_xdf(ctx.tmp / name) if s["info"]["type"][0] == "EEG"]
        index = np.asarray(eeg["time_series"])[:, -1].astype(np.int64)
        if not np.array_equal(index, np.arange(pushed)):
            return f"recorded {index.size} of {pushed} samples (or out of order)"
        return None

    return check


def shape_change(ctx: Context) -> None:
    """Setup: one source_id streams 32 channels, vanishes, comes back with 16."""
    sid = f"{ctx.uid}-shape"
    counts = ctx.notes.setdefault("pushed", {})

    def run() -> None:
        rate = 250.0
        for n_ch, seconds in ((32, 1.0), (16, 1.0)):
            info = pylsl.StreamInfo(sid, "EEG", n_ch, rate, "float32", sid)
            outlet = pylsl.StreamOutlet(info)
            if not outlet.wait_for_consumers(40):
                return
            n = int(rate * seconds)
            t0 = pylsl.local_clock()
            for k in range(0, n, 25):
                chunk = np.full((25, n_ch), float(n_ch), np.float32)
                outlet.push_chunk(chunk, [t0 + (k + i) / rate for i in range(25)])
                time.sleep(0.1)
            counts[n_ch] = n
            time.sleep(0.5)  # the recorder pulls the last chunk
            del outlet
            if n_ch == 32:
                time.sleep(1.0)  # gone for a second before it comes back

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


def shape_change_check(ctx: Context, out: Outcome) -> str | None:
    ctx.notes["thread"].join(15)
    pushed = ctx.notes["pushed"]
    streams = read_xdf(ctx.tmp / "shape.xdf")
    got = {}
    for s in streams:
        ts = np.asarray(s["time_stamps"], float)
        if ts.size and (not np.all(np.isfinite(ts)) or np.ptp(ts) > 3600):
            return "timestamps garbled"
        n_ch = int(s["info"]["channel_count"][0])
        got[n_ch] = got.get(n_ch, 0) + len(ts)
    total = sum(pushed.values())
    if got != pushed:
        return f"read {sum(got.values())} of {total} samples ({got} vs pushed {pushed})"
    return None


def junk_moves(ctx: Context) -> None:
    """Setup: a moves stream that sends junk move markers, then two good ones."""
    name = f"{ctx.uid}-moves"
    junk = [
        '{"move": 1e400, "state": 1, "x": 0, "y": 0, "action": "up"}',
        '{"move": 1, "state": 100000, "x": 0, "y": 0, "action": "up"}',
        '{"move": 2, "state": -5, "x": 0, "y": 0, "action": "up"}',
        '{"move": 3, "state": 4, "x": 0, "y": 0, "action": "fly"}',
        "[[[[",
    ]
    good = [
        '{"move": 4, "state": 4, "x": 0, "y": 0, "action": "up"}',
        '{"move": 5, "state": 14, "x": 0, "y": 1, "action": "up"}',
    ]

    def run() -> None:
        outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "Markers", 1, 0, "string", name))
        if not outlet.wait_for_consumers(40):
            return
        time.sleep(0.2)
        for text in [*junk, *good]:
            outlet.push_sample([text])
            time.sleep(0.1)
        time.sleep(1.5)  # the subject pulls them before the stream goes (its buffer goes too)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


_FLAPPING_OUTLETS = """
import sys, time
import numpy as np, pylsl
name, subject, n, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
rng = np.random.default_rng(seed)
pylsl.resolve_byprop("name", subject, minimum=1, timeout=40)  # the subject listens from now on
for _ in range(n):
    outlet = pylsl.StreamOutlet(pylsl.StreamInfo(name, "Markers", 1, 0, "string", name))
    time.sleep(float(rng.uniform(0.0, 0.2)))
    del outlet
    print("gone", flush=True)
    time.sleep(float(rng.uniform(0.0, 0.05)))
"""
FLAPS = 40


def flapping_moves(ctx: Context) -> None:
    """Setup: a session's moves outlet that appears and vanishes 40 times (sessions back to
    back, the documented two-terminal workflow), so the subject often connects to one that
    is just going away."""
    name, subject = f"{ctx.uid}-moves", f"{ctx.uid}-eeg"
    ctx.notes["flapped"] = 0

    def run() -> None:
        # In a child process: liblsl crashes now and then (SIGSEGV in StreamOutlet.__del__,
        # about one run in ten here) when one thread makes and drops outlets this fast; that
        # must not take pytest down, and a crashed helper goes on with the flaps left.
        for attempt in range(5):
            left = FLAPS - int(ctx.notes["flapped"])
            if left <= 0:
                return
            script = [sys.executable, "-c", _FLAPPING_OUTLETS, name, subject, str(left)]
            done = subprocess.run(
                [*script, str(7 + attempt)], check=False, timeout=90, capture_output=True, text=True
            )
            ctx.notes["flapped"] = int(ctx.notes["flapped"]) + done.stdout.count("gone")
            ctx.notes["helper"] = (done.returncode, done.stderr[-200:])

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


def flapped_through(ctx: Context, out: Outcome) -> str | None:
    """The moves outlet really came and went 40 times (else the row proved nothing)."""
    ctx.notes["thread"].join(5)
    if ctx.notes["flapped"] >= FLAPS:
        return None
    return f"the outlets flapped {ctx.notes['flapped']} of {FLAPS} times: {ctx.notes.get('helper')}"


def two_sources_one_name(ctx: Context) -> None:
    """Setup: two EEG sources with the same name (another rig, a forgotten synth)."""
    name = f"{ctx.uid}-eeg"
    for k in (1, 2):
        ctx.synth(name, source_id=f"{name}-{k}", open_loop=True)
    wait_for(ctx, None, name, n=2)


def session_left_a_readable_folder(folder: str, ending: tuple[str, ...], *, footers=True):
    """A session that ended abnormally: summary.json says how, the agent log has only whole
    lines, the recording reads back (with footers after a clean stop)."""

    def check(ctx: Context, out: Outcome) -> str | None:
        import json

        path = ctx.tmp / folder
        summaries = sorted(path.rglob("summary.json"))
        if not summaries:
            return "no summary.json"
        said = [json.loads(p.read_text()) for p in summaries]
        last = said[-1]
        if last.get("ending", last.get("status")) not in ending:
            return f"summary says {last.get('ending', last.get('status'))!r}"
        for log in path.rglob("agent_log.jsonl"):
            text = log.read_text()
            if text and not text.endswith("\n"):
                return f"{log.name} cut mid-line"
            for line in text.splitlines():
                json.loads(line)
        recordings = sorted(path.rglob("recording.xdf"))
        if not recordings:
            return "no recording"
        for rec in recordings:
            try:
                streams = read_xdf(rec)
            except Exception as exc:
                return f"{rec.name} unreadable ({type(exc).__name__})"
            if footers and not all("footer" in x for x in streams if len(x["time_stamps"])):
                return f"{rec.relative_to(ctx.tmp)} without footers"
        return None

    return check


def summary_says(folder: str, pattern: str):
    """``summary.json`` of the session in ``folder`` says ``pattern`` (why it ended)."""

    def check(ctx: Context, out: Outcome) -> str | None:
        text = (ctx.tmp / folder / "summary.json").read_text()
        return None if re.search(pattern, text) else f"summary.json does not say {pattern!r}"

    return check


def all_of(*checks):
    """Every check holds (the first loss found is reported)."""

    def check(ctx: Context, out: Outcome) -> str | None:
        for one in checks:
            lost = one(ctx, out)
            if lost:
                return lost
        return None

    return check


def closed_loop_synth(ctx: Context) -> None:
    """Setup: the synthetic subject listening to the session's moves (the two-terminal way)."""
    ctx.synth(f"{ctx.uid}-eeg", moves_stream=f"{ctx.uid}-moves")
    wait_for(ctx, None, f"{ctx.uid}-eeg")


def closed_loop_synth_process(ctx: Context) -> subprocess.Popen:
    """Setup: :func:`closed_loop_synth` as its own ``errp-irl synth`` process (for rows that
    stop or signal the source)."""
    proc = ctx.errp_irl("synth", "--name", f"{ctx.uid}-eeg", "--moves-stream", f"{ctx.uid}-moves")
    wait_for(ctx, proc, f"{ctx.uid}-eeg")
    return proc


def workers_started(n: int):
    """``until``: the command has started ``n`` joblib (loky) worker processes."""

    def until(ctx: Context) -> bool:
        try:
            kids = psutil.Process(ctx.proc.pid).children(recursive=True)
            return sum("LokyProcess" in " ".join(k.cmdline()) for k in kids) >= n
        except psutil.Error:
            return False

    return until


def setup_done(ctx: Context) -> bool:
    """The setup's stream thread has done its part."""
    return not ctx.notes["thread"].is_alive()


def source_at_rate(declared: float, delivered: float, seconds: float = 40.0):
    """Setup: an EEG outlet that declares ``declared`` Hz and delivers ``delivered`` Hz
    (stamped on arrival, as a careless amplifier app does)."""

    def setup(ctx: Context) -> None:
        name = f"{ctx.uid}-eeg"
        stop = threading.Event()
        ctx.notes["stop"] = stop
        labels = ["Fz", "FCz", "Cz", "CPz", "Pz", "Oz", "C3", "C4"]
        from app.streams.info import stream_info

        info = stream_info(name, "EEG", labels, declared, name)
        outlet = pylsl.StreamOutlet(info)
        rng = np.random.default_rng(0)

        def run() -> None:
            t_end = time.monotonic() + seconds
            sent = 0
            t0 = time.monotonic()
            while not stop.is_set() and time.monotonic() < t_end:
                due = int((time.monotonic() - t0) * delivered) - sent
                if due > 0:
                    outlet.push_chunk(rng.normal(0, 10, (due, len(labels))).astype(np.float32))
                    sent += due
                time.sleep(0.02)

        th = threading.Thread(target=run, daemon=True)
        th.start()
        ctx.notes["thread"] = th
        if not pylsl.resolve_byprop("name", name, minimum=1, timeout=20):
            raise RuntimeError("rate source did not appear")

    return setup


def session_warned_of_rate(ctx: Context, out: Outcome) -> str | None:
    """The session's own rate monitor warned (the montage check before it warns too, as
    ``check: ...``; the monitor runs with the session, which must go on)."""
    pattern = r"^\S+ EEG stream .*delivers 4[89]\d\.\d Hz but declares 512"
    said = re.search(pattern, out.stderr, re.MULTILINE)
    return None if said else "no rate warning from the session"


def stall_source(ctx: Context) -> None:
    """Setup: the closed-loop synthetic subject, SIGSTOPped for 5 s once the session runs."""
    proc = closed_loop_synth_process(ctx)

    def run() -> None:
        log = ctx.tmp / "out" / "agent_log.jsonl"
        deadline = time.monotonic() + 60
        # freeze the source once the session has shown two moves
        while time.monotonic() < deadline:
            if log.exists() and log.read_text().count('"event":"move"') >= 2:
                break
            time.sleep(0.05)
        ctx.notes["stopped_at"] = pylsl.local_clock()
        os.kill(proc.pid, signal.SIGSTOP)
        time.sleep(5.0)
        os.kill(proc.pid, signal.SIGCONT)
        ctx.notes["continued_at"] = pylsl.local_clock()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


def paused_for_the_stall(ctx: Context, out: Outcome) -> str | None:
    import json

    ctx.notes["thread"].join(20)
    summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
    stalled = (ctx.notes["stopped_at"], ctx.notes["continued_at"])
    pauses = summary.get("stream_pauses") or []
    if not pauses:
        return "no pause for a 5 s stall"
    log = (ctx.tmp / "out" / "agent_log.jsonl").read_text().splitlines()
    moves = [json.loads(x) for x in log if '"event":"move"' in x]
    # a move shown more than the 1 s stall threshold after the source froze: watched for nothing
    during = [m for m in moves if stalled[0] + 1.5 < m["time"] < stalled[1]]
    return f"{len(during)} moves shown during the stall" if during else None


def stall_session(ctx: Context) -> None:
    """Setup: the closed-loop subject; the session itself is SIGSTOPped for 5 s once it has
    shown its first move (within the first seconds its rate monitor judges)."""
    closed_loop_synth(ctx)

    def run() -> None:
        log = ctx.tmp / "out" / "agent_log.jsonl"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if log.exists() and '"event":"move"' in log.read_text():
                break
            time.sleep(0.05)
        if ctx.proc is None or ctx.proc.poll() is not None:
            return
        os.kill(ctx.proc.pid, signal.SIGSTOP)
        time.sleep(5.0)
        os.kill(ctx.proc.pid, signal.SIGCONT)
        ctx.notes["paused"] = True

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


def session_went_on(ending: str):
    def check(ctx: Context, out: Outcome) -> str | None:
        ctx.notes["thread"].join(20)
        if not ctx.notes.get("paused"):
            return "the session was never paused (the row proved nothing)"
        summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
        if summary.get("ending") != ending:
            return f"summary ending {summary.get('ending')!r}"
        return None

    return check


def eeg_comes_back_smaller(ctx: Context) -> None:
    """Setup: the closed-loop subject (32 channels); after the session's first move it is
    replaced by one with the same name and source id but 16 channels."""
    name = f"{ctx.uid}-eeg"
    kwargs = {"source_id": f"{name}-src", "moves_stream": f"{ctx.uid}-moves"}
    first = ctx.synth(name, **kwargs)
    wait_for(ctx, None, name)

    def run() -> None:
        log = ctx.tmp / "out" / "agent_log.jsonl"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if log.exists() and '"event":"move"' in log.read_text():
                break
            time.sleep(0.05)
        first.stop()  # its outlets leave the network, as when its process ends
        ctx.synth(name, n_channels=16, **kwargs)
        ctx.notes["replaced"] = True

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


def clock_jump(seconds: float):
    """Setup: a 32-channel 512 Hz EEG outlet (10 µV noise) whose time stamps jump by
    ``seconds`` (its clock set back or forward) once the session has shown its first move."""

    def setup(ctx: Context) -> None:
        from app.streams.info import stream_info
        from app.synth.signal import channel_names

        name = f"{ctx.uid}-eeg"
        labels = channel_names(32)
        info = stream_info(name, "EEG", labels, 512.0, f"{name}-src")
        outlet = pylsl.StreamOutlet(info)
        stop = threading.Event()
        ctx.notes["stop"] = stop
        log = ctx.tmp / "out" / "agent_log.jsonl"
        rng = np.random.default_rng(0)

        def run() -> None:
            t0, sent, offset = pylsl.local_clock(), 0, 0.0
            while not stop.is_set() and pylsl.local_clock() - t0 < 60:
                if not offset and log.exists() and '"event":"move"' in log.read_text():
                    offset = seconds
                    ctx.notes["jumped"] = True
                due = int((pylsl.local_clock() - t0) * 512) - sent
                if due > 0:
                    x = rng.normal(0, 10, (due, len(labels))).astype(np.float32)
                    outlet.push_chunk(x, t0 + offset + np.arange(sent, sent + due) / 512)
                    sent += due
                time.sleep(0.02)

        th = threading.Thread(target=run, daemon=True)
        th.start()
        ctx.notes["thread"] = th

    return setup


def nan_source(ctx: Context) -> None:
    """Setup: an 8-channel 256 Hz EEG outlet (10 µV noise) with 0.5 s of NaN on Cz, 1.5 s in."""
    name = f"{ctx.uid}-eeg"
    stop = threading.Event()
    ctx.notes["stop"] = stop
    labels = ["Fz", "FCz", "Cz", "CPz", "Pz", "Oz", "C3", "C4"]
    from app.streams.info import stream_info

    info = stream_info(name, "EEG", labels, 256.0, name)
    outlet = pylsl.StreamOutlet(info)
    rng = np.random.default_rng(0)

    def run() -> None:
        outlet.wait_for_consumers(30)
        t0, sent = time.monotonic(), 0
        while not stop.is_set() and time.monotonic() - t0 < 30:
            due = int((time.monotonic() - t0) * 256) - sent
            if due > 0:
                x = rng.normal(0, 10, (due, len(labels))).astype(np.float32)
                k = np.arange(sent, sent + due)
                x[(k >= 384) & (k < 512), 2] = np.nan
                outlet.push_chunk(x)
                sent += due
            time.sleep(0.02)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th
    if not pylsl.resolve_byprop("name", name, minimum=1, timeout=20):
        raise RuntimeError("NaN source did not appear")


def check_said(pattern: str, within: float):
    """The check failed for the reason it should, and did not wait long to say so."""

    def check(ctx: Context, out: Outcome) -> str | None:
        if out.seconds > within:
            return f"took {out.seconds:.0f} s"
        said = re.search(pattern, out.stderr + ctx.notes.get("stdout", ""))
        return None if said else f"did not say {pattern!r}: {out.stderr[-160:]!r}"

    return check


def folder_untouched(ctx: Context, out: Outcome) -> str | None:
    rec = ctx.tmp / "out" / "recording.xdf"
    return None if rec.read_bytes() == b"participant 1" else "the earlier recording was changed"


def recording_failed_summary(ctx: Context, out: Outcome) -> str | None:
    import json

    path = ctx.tmp / "out" / "summary.json"
    if not path.exists():
        return "no summary.json"
    summary = json.loads(path.read_text())
    if summary.get("ending") != "recording-failed":
        return f"summary ending {summary.get('ending')!r}"
    if not isinstance(summary.get("recording_failed_at_move"), int):
        return "summary does not say at which move"
    return session_left_a_readable_folder("out", ("recording-failed",), footers=False)(ctx, out)


def two_moves_heard(ctx: Context, out: Outcome) -> str | None:
    m = re.search(r"(\d+) moves", out.stderr)
    if not m:
        return "no move count"
    return None if int(m.group(1)) == 2 else f"{m.group(1)} of 2 good moves"


def rogue_streams(ctx: Context) -> None:
    """Setup: the closed-loop subject, and once the session runs, another process's streams
    with the session's names: ``-labels`` and ``-errp`` (all "error"), ``-moves``, and an EEG
    stream of the session's EEG name (another rig, a second session with the same prefix)."""
    closed_loop_synth(ctx)
    stop = threading.Event()
    ctx.notes["stop"] = stop
    uid = ctx.uid

    def run() -> None:
        log = ctx.tmp / "out" / "agent_log.jsonl"
        deadline = time.monotonic() + 60
        while not log.exists() and time.monotonic() < deadline and not stop.is_set():
            time.sleep(0.05)

        def info(name, kind, n, rate, fmt):
            return pylsl.StreamInfo(f"{uid}-{name}", kind, n, rate, fmt, f"rogue-{uid}-{name}")

        outlets = {
            "labels": pylsl.StreamOutlet(info("labels", "Markers", 1, 0, "string")),
            "moves": pylsl.StreamOutlet(info("moves", "Markers", 1, 0, "string")),
            "errp": pylsl.StreamOutlet(info("errp", "ErrP", 2, 0, "double64")),
            "eeg": pylsl.StreamOutlet(info("eeg", "EEG", 32, 512.0, "float32")),
        }
        k = 0
        while not stop.is_set() and time.monotonic() < deadline:
            outlets["labels"].push_sample(["error"])
            move = {"move": 1000 + k, "state": 4, "x": 0, "y": 0, "action": "up"}
            outlets["moves"].push_sample([json.dumps(move)])
            outlets["errp"].push_sample([float(k), 0.99])
            outlets["eeg"].push_chunk(np.zeros((51, 32), np.float32))
            k += 1
            time.sleep(0.1)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    ctx.notes["thread"] = th


def only_own_streams_private(ctx: Context, out: Outcome) -> str | None:
    """The recording holds none of the rogue streams, its labels are the session's own, and
    under umask 000 the folder is 0700, its files 0600 (the recording 0640)."""
    streams = read_xdf(ctx.tmp / "out" / "recording.xdf")
    rogue = [s["info"]["name"][0] for s in streams if "rogue" in s["info"]["source_id"][0]]
    if rogue:
        return f"recorded another process's {', '.join(sorted(rogue))}"
    summary = json.loads((ctx.tmp / "out" / "summary.json").read_text())
    (labels,) = [s for s in streams if s["info"]["name"][0].endswith("-labels")]
    if len(labels["time_stamps"]) != summary["moves"]:
        return f"{len(labels['time_stamps'])} labels for {summary['moves']} moves"
    modes = {p.name: p.stat().st_mode & 0o777 for p in (ctx.tmp / "out").iterdir()}
    want = {n: 0o640 if n.endswith(".xdf") else 0o600 for n in modes}
    folder = (ctx.tmp / "out").stat().st_mode & 0o777
    wrong = [f"{n} {oct(m)}" for n, m in modes.items() if m != want[n]]
    if folder != 0o700:
        wrong.insert(0, f"out/ {oct(folder)}")
    return f"under umask 000: {', '.join(wrong)}" if wrong else None


def link_target_untouched(ctx: Context, out: Outcome) -> str | None:
    target = ctx.tmp / "target.txt"
    if target.read_text() != "someone else's file\n":
        return "wrote through the symbolic link into its target"
    return None


def simulate_results_untouched(ctx: Context, out: Outcome) -> str | None:
    summary = ctx.tmp / "out" / "summary.json"
    return None if summary.read_text() == '{"earlier": true}\n' else "earlier results replaced"


# -- the table -----------------------------------------------------------------------------
SESSION = ("session", "--config", "{tmp}/c.toml", "--headless", "--mode", "calibration")
SESSION_OUT = (*SESSION, "--out", "{tmp}/out")
#: Moves 0.75 s apart (the default 1.5 s) where a row needs a few moves, not a person's pace.
BRISK = ("--interval", "0.75")
TRUTH = "{uid}-eeg-truth"  # the synthetic subject's labels, recorded beside the session's


def config_case(id_: str, section: str, key: str, value: str, line: str) -> Fault:
    return Fault(
        id=id_,
        what=f"[{section}] {key} = {value}" if section else f"{key} = {value}",
        argv=SESSION_OUT,
        files={"c.toml": session_config(section, key, value)},
        exit=2,
        line=ONE_LINE + line,
        check=no_folder("out"),
        timeout=30,
    )


CONFIG = [
    config_case("cfg-move-interval-inf", "pacing", "move_interval", "inf", "move_interval"),
    config_case("cfg-lead-in-nan", "pacing", "lead_in", "nan", "lead_in"),
    config_case("cfg-iteration-pause-nan", "pacing", "iteration_pause", "nan", "iteration_pause"),
    config_case("cfg-speed-inf", "pacing", "speed", "inf", "speed"),
    config_case("cfg-resolve-timeout-0", "streams", "resolve_timeout", "0", "resolve_timeout"),
    config_case("cfg-decision-timeout-nan", "decoder", "decision_timeout", "nan", "decision"),
    config_case("cfg-seed-negative", "", "seed", "-1", "seed"),
    config_case("cfg-gamma-5", "irl", "gamma", "5", "gamma"),
    config_case("cfg-epsilon-negative", "irl", "epsilon", "-1", "epsilon"),
    config_case("cfg-algorithm-foo", "irl", "algorithm", '"foo"', "algorithm"),
    config_case("cfg-prior-2", "irl", "prior", "2", "prior"),
    config_case("cfg-cal-errors-neg", "task", "calibration_errors", "-1", "calibration_errors"),
    config_case("cfg-unknown-key", "irl", "gama", "0.9", "unknown key 'gama'"),
    Fault(
        id="cfg-not-toml",
        what="config file is not TOML",
        argv=SESSION_OUT,
        files={"c.toml": "[pacing\nmove_interval = "},
        exit=2,
        line=ONE_LINE + "not valid TOML",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-out-is-a-file",
        what="--out names an existing file",
        argv=(*SESSION, "--out", "{tmp}/afile"),
        files={"c.toml": session_config("", "seed", "0"), "afile": "keep me\n"},
        exit=2,
        line=ONE_LINE + r"out .*is a file",
    ),
    Fault(
        id="flag-session-speed-inf",
        what="session --speed inf",
        argv=(*SESSION_OUT, "--speed", "inf", "--clock-origin", "1"),
        files={"c.toml": session_config("", "seed", "0")},
        exit=2,
        line=ONE_LINE + r"speed",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-session-interval-nan",
        what="session --interval nan",
        argv=(*SESSION_OUT, "--interval", "nan"),
        files={"c.toml": session_config("", "seed", "0")},
        exit=2,
        line=ONE_LINE + r"interval",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-demo-speed-inf",
        what="demo --speed inf",
        argv=("demo", "--headless", "--speed", "inf", "--out", "{tmp}/out", "--prefix", "{uid}"),
        exit=2,
        line=ONE_LINE + r"speed",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-replay-speed-inf",
        what="replay --speed inf",
        argv=("replay", "small.xdf", "--speed", "inf", "--name", "{uid}"),
        setup=small_xdf,
        exit=2,
        line=ONE_LINE + r"speed",
    ),
    Fault(
        id="flag-synth-clock-speed-inf",
        what="synth --clock-speed inf",
        argv=("synth", "--name", "{uid}-eeg", "--clock-speed", "inf", "--duration", "2"),
        exit=2,
        line=ONE_LINE + r"clock-speed",
    ),
    Fault(
        id="flag-synth-srate-nan",
        what="synth --srate nan",
        argv=("synth", "--name", "{uid}-eeg", "--srate", "nan", "--duration", "2"),
        exit=2,
        line=ONE_LINE + r"(srate|sampling rate)",
    ),
    Fault(
        id="flag-record-duration-nan",
        what="record --duration nan",
        argv=("record", "r.xdf", "--match", "^{uid}", "--duration", "nan", "--wait", "1"),
        exit=2,
        line=ONE_LINE + r"duration",
        check=no_folder("r.xdf"),
    ),
    Fault(
        id="flag-simulate-epsilon-inf",
        what="simulate --epsilon inf",
        argv=("simulate", "--runs", "1", "--epsilon", "inf", "--out", "{tmp}/out", "--jobs", "1"),
        exit=2,
        line=ONE_LINE + r"epsilon",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-calibrate-l-freq-nan",
        what="calibrate --l-freq nan",
        argv=(
            "calibrate",
            CAL,
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
            "--l-freq",
            "nan",
        ),
        exit=2,
        line=ONE_LINE + r"l-freq",
        check=no_folder("m.skops"),
    ),
]

FILES = [
    Fault(
        id="file-replay-not-xdf",
        what="replay a file of random bytes named .xdf",
        argv=("replay", "junk.xdf", "--name", "{uid}"),
        files={"junk.xdf": bytes(range(256)) * 40},
        exit=2,
        line=ONE_LINE,
    ),
    Fault(
        id="file-replay-truncated",
        what="replay an XDF cut in the middle of a chunk",
        argv=("replay", "cut.xdf", "--name", "{uid}", "--speed", "20"),
        setup=lambda ctx: (small_xdf(ctx, "whole.xdf"), _truncate(ctx, "whole.xdf", "cut.xdf")),
        exit=0,
        line=r"done: \d+ samples pushed",
    ),
    Fault(
        id="file-session-replay-not-a-session",
        what="session --mode replay of an XDF that is no session recording",
        argv=(
            "session",
            "--mode",
            "replay",
            "--recording",
            "small.xdf",
            "--model",
            "m.skops",
            "--out",
            "out",
        ),
        setup=small_xdf,
        files={"m.skops": b"PK\x03\x04" + bytes(200)},
        exit=2,
        line=ONE_LINE + r"no errp-irl move markers .*errp-irl replay FILE",
        check=no_folder("out"),
    ),
    Fault(
        id="file-calibrate-missing",
        what="calibrate a file that does not exist",
        argv=(
            "calibrate",
            "nope.csv",
            "--error-marker",
            "2",
            "--correct-marker",
            "1",
            "--out",
            "m.skops",
        ),
        exit=2,
        line=ONE_LINE + "not found",
    ),
    Fault(
        id="file-evaluate-junk-model",
        what="evaluate with a model file of junk",
        argv=("evaluate", "m.skops", CAL, "--out", "e.json"),
        setup=calibration_fif,
        files={"m.skops": b"PK\x03\x04" + bytes(200)},
        exit=2,
        line=ONE_LINE,
        check=no_folder("e.json"),
    ),
]


def _truncate(ctx: Context, src: str, dst: str) -> None:
    data = (ctx.tmp / src).read_bytes()
    (ctx.tmp / dst).write_bytes(data[: len(data) - 700])


DISK = [
    Fault(
        id="disk-record-fsize",
        what="record with a 150 kB file-size limit (ulimit -f)",
        argv=("record", "r.xdf", "--match", "^{uid}-eeg$", "--wait", "40"),
        setup=synth_source(),
        fsize=150_000,  # ~2 s of the synth's 32 channels, a few whole chunks
        exit=2,
        line=ONE_LINE + r"(File too large|No space)",
        check=disk_full_check("r.xdf"),
        timeout=60,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="disk-simulate-fsize",
        what="simulate with a 2 kB file-size limit",
        argv=(
            "simulate",
            "--runs",
            "2",
            "--jobs",
            "1",
            "--max-iterations",
            "3",
            "--out",
            "{tmp}/out",
            "--no-progress",
        ),
        fsize=2_000,
        exit=2,
        line=ONE_LINE + r"File too large",
        check=lambda ctx, out: (
            "partial outputs"
            if (ctx.tmp / "out").exists() and any((ctx.tmp / "out").iterdir())
            else None
        ),
    ),
    Fault(
        id="disk-calibrate-fsize",
        what="calibrate with a 20 kB file-size limit",
        argv=(
            "calibrate",
            CAL,
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
            "--classifier",
            "lda",
            "--picks",
            "Fz,FCz,Cz,C3",
            "--permutations",
            "0",  # the significance test (20 more selections) would only delay the write
        ),
        setup=calibration_fif,
        fsize=20_000,
        exit=2,
        line=ONE_LINE + r"File too large",
        check=together("m.skops", "m.skops.json", "m.skops.png"),
        timeout=120,  # a whole calibration before the write: 72 s at load 10 on 2 cores
        slow=True,
    ),
]

SIGNALS = [
    Fault(
        id=f"sig-record-{sig.name}",
        what=f"{sig.name} to record while it records",
        argv=("record", "r.xdf", "--match", "^{uid}-eeg", "--wait", "40"),
        setup=synth_source(),
        signal=sig,
        ready="recording to",
        after=1.0,
        exit=128 + sig,
        check=xdf_holds_what_was_recorded("r.xdf"),
        lsl=True,
        slow=True,
    )
    for sig in (SIGINT, SIGTERM, signal.SIGHUP)
] + [
    Fault(
        id="sig-synth-SIGTERM",
        what="SIGTERM to synth while it streams",
        argv=("synth", "--name", "{uid}-eeg", "--open-loop"),
        signal=SIGTERM,
        ready="streaming",
        after=0.5,
        exit=143,
        lsl=True,
    ),
    Fault(
        id="sig-replay-SIGTERM",
        what="SIGTERM to replay while it plays",
        argv=("replay", "small.xdf", "--name", "{uid}", "--loop"),
        setup=small_xdf,
        signal=SIGTERM,
        ready="replaying",
        after=0.5,
        exit=143,
        lsl=True,
    ),
    Fault(
        id="sig-simulate-SIGTERM",
        what="SIGTERM to simulate with 2 joblib workers",
        argv=("simulate", "--runs", "400", "--jobs", "2", "--out", "{tmp}/out", "--no-progress"),
        signal=SIGTERM,
        until=workers_started(2),
        after=0.5,
        exit=143,
        check=lambda ctx, out: (
            "partial outputs"
            if (ctx.tmp / "out").exists() and any((ctx.tmp / "out").iterdir())
            else None
        ),
        slow=True,
    ),
    Fault(
        id="sig-simulate-SIGINT",
        what="Ctrl-C to simulate with 2 joblib workers",
        argv=("simulate", "--runs", "400", "--jobs", "2", "--out", "{tmp}/out", "--no-progress"),
        signal=SIGINT,
        until=workers_started(2),
        after=0.5,
        exit=130,
        slow=True,
    ),
    Fault(
        id="sig-calibrate-SIGTERM",
        what="SIGTERM to calibrate while it cross-validates",
        argv=(
            "calibrate",
            CAL,
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
            "--classifier",
            "all",
        ),
        signal=SIGTERM,
        setup=calibration_fif,
        ready=r"candidate \S+ .*CV AUC",  # the first of several candidates, then 20 permutations
        after=0.3,
        exit=143,
        check=together("m.skops", "m.skops.json", "m.skops.png"),
        slow=True,
    ),
]

STREAMS = [
    Fault(
        id="stream-shape-change",
        what="a source comes back with 16 instead of 32 channels while recorded",
        argv=("record", "shape.xdf", "--match", "^{uid}-shape$", "--wait", "40"),
        setup=shape_change,
        signal=SIGINT,
        ready="recording to",
        until=setup_done,
        after=0.5,
        exit=130,
        check=shape_change_check,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="stream-source-exits",
        what="the source ends by itself (2 s after the recorder connects) while recorded",
        argv=("record", "r.xdf", "--match", "^{uid}-eeg$", "--wait", "40", "--duration", "6"),
        setup=source_that_ends(2.0),
        exit=0,
        check=pushed_all_recorded("r.xdf"),
        lsl=True,
        slow=True,
    ),
    Fault(
        id="stream-junk-moves",
        what="closed-loop synth hears move markers 1e400, state 100000, state -5, ...",
        argv=("synth", "--name", "{uid}-eeg", "--moves-stream", "{uid}-moves"),
        setup=junk_moves,
        signal=SIGTERM,
        ready="streaming",
        until=setup_done,
        after=0.5,
        exit=143,
        check=two_moves_heard,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="stream-duplicate-eeg-name",
        what="session while two EEG streams carry the name it was given",
        argv=(*SESSION_OUT, "--eeg-stream", "{uid}-eeg", "--moves", "3", "--interval", "0.5"),
        files={"c.toml": LIVE_SESSION},
        setup=two_sources_one_name,
        exit=2,
        line=ONE_LINE + r"2 LSL streams match",
        check=no_folder("out"),
        timeout=60,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="stream-moves-flapping",
        what="closed-loop synth while the moves stream appears and vanishes 40 times",
        argv=("synth", "--name", "{uid}-eeg", "--moves-stream", "{uid}-moves"),
        setup=flapping_moves,
        signal=SIGTERM,
        ready="streaming",
        until=setup_done,
        after=0.5,
        exit=143,
        check=flapped_through,
        lsl=True,
        slow=True,
    ),
]

SESSIONS = [
    Fault(
        id=f"sig-session{'-gui' if gui else ''}-{sig.name}",
        what=f"{sig.name} to a {'GUI' if gui else 'headless'} calibration session mid-block",
        argv=(
            *SESSION_OUT,
            *(() if gui else ("--headless",)),
            "--moves",
            "200",
            "--truth-stream",
            "{uid}-eeg-truth",
        ),
        files={"c.toml": LIVE_SESSION},
        setup=closed_loop_synth,
        signal=sig,
        ready="session running",
        after=1.5,  # between the first and the second move (lead-in 0.5 s, then every 1.5 s)
        exit=128 + sig,
        check=session_left_a_readable_folder("out", ("interrupted", "stopped")),
        lsl=True,
        slow=True,
    )
    for sig, gui in (
        (SIGINT, False),
        (SIGTERM, False),
        (signal.SIGHUP, False),
        (SIGINT, True),
        (SIGTERM, True),
    )
] + [
    Fault(
        id=f"sig-demo{'-gui' if gui else ''}-SIGINT",
        what=f"Ctrl-C to the {'GUI' if gui else 'headless'} demo during its calibration block",
        argv=(
            "demo",
            *(() if gui else ("--headless",)),
            "--fast",
            "--out",
            "{tmp}/out",
            "--prefix",
            "{uid}",
        ),
        signal=SIGINT,
        ready="session running",
        after=1.5,  # some moves into its 4x timeline
        exit=130,
        check=session_left_a_readable_folder("out", ("interrupted", "stopped")),
        lsl=True,
        slow=True,
    )
    for gui in (False, True)
]

SESSIONS += [
    Fault(
        id="session-out-holds-a-session",
        what="session --out an earlier session's folder (no --overwrite)",
        argv=SESSION_OUT,
        files={"c.toml": LIVE_SESSION, "out/recording.xdf": "participant 1"},
        exit=2,
        line=ONE_LINE + r"already holds files",
        check=folder_untouched,
    ),
    Fault(
        id="session-failed-start",
        what="session whose EEG stream never appears",
        argv=SESSION_OUT,
        files={"c.toml": session_config("", "seed", "0")},
        exit=2,
        line=ONE_LINE + r"no LSL stream",
        check=no_folder("out"),
    ),
    Fault(
        id="session-disk-full",
        what="calibration session with a 300 kB file-size limit (the recording fills it)",
        argv=(*SESSION_OUT, "--headless", "--moves", "200", "--truth-stream", "{uid}-eeg-truth"),
        files={"c.toml": LIVE_SESSION},
        setup=closed_loop_synth,
        fsize=300_000,  # full after 2 moves or so
        exit=2,
        line=ONE_LINE + r"recording .*failed.*move \d+",
        check=recording_failed_summary,
        timeout=90,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="session-source-stalls",
        what="the EEG source is SIGSTOPped for 5 s mid-session",
        # frozen after 2 moves, 2 more after it comes back
        argv=(*SESSION_OUT, "--headless", "--moves", "4", *BRISK, "--truth-stream", TRUTH),
        files={"c.toml": LIVE_SESSION},
        setup=stall_source,
        exit=0,
        check=paused_for_the_stall,
        timeout=120,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="session-rate-half",
        what="EEG stream declares 512 Hz, delivers 256 Hz",
        argv=(*SESSION_OUT, "--headless", "--moves", "8"),
        files={"c.toml": LIVE_SESSION},
        setup=source_at_rate(512.0, 256.0),
        exit=2,
        line=ONE_LINE + r"delivers 25\d\.\d Hz but declares 512 Hz",
        timeout=60,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="session-rate-5-percent",
        what="EEG stream declares 512 Hz, delivers 486 Hz (a warning, the session goes on)",
        # the last move 8 s in; the session's rate monitor judges ~6 s in
        argv=(*SESSION_OUT, "--headless", "--moves", "6"),
        files={"c.toml": LIVE_SESSION},
        setup=source_at_rate(512.0, 486.0),
        exit=0,
        check=session_warned_of_rate,
        timeout=60,
        lsl=True,
        slow=True,
    ),
]

LOST = [
    Fault(
        id="session-itself-stopped",
        what="the session process is SIGSTOPped for 5 s while its rate monitor measures",
        argv=(*SESSION_OUT, "--headless", "--moves", "6", *BRISK, "--truth-stream", TRUTH),
        files={"c.toml": LIVE_SESSION},
        setup=stall_session,
        exit=0,
        check=session_went_on("calibration-done"),
        timeout=90,
        lsl=True,
        slow=True,
    ),
]

LOST += [
    Fault(
        id=f"session-eeg-clock-{way}",
        what=f"the session's EEG time stamps jump {way} by 10 s after its first move",
        argv=(*SESSION_OUT, "--headless", "--moves", "10"),
        files={"c.toml": LIVE_SESSION},
        setup=clock_jump(offset),
        exit=2,
        line=ONE_LINE + rf"time stamps of .* jumped {way}",
        check=all_of(
            session_left_a_readable_folder("out", ("failed",), footers=False),
            summary_says("out", rf"jumped {way}"),
        ),
        timeout=90,
        lsl=True,
        slow=True,
    )
    for way, offset in (("back", -10.0), ("forward", 10.0))
] + [
    Fault(
        id="session-eeg-shape-change",
        what="the session's EEG source comes back with 16 instead of 32 channels",
        argv=(*SESSION_OUT, "--headless", "--moves", "40"),
        files={"c.toml": LIVE_SESSION},
        setup=eeg_comes_back_smaller,
        exit=2,
        line=ONE_LINE + r"came back with another shape",
        check=session_left_a_readable_folder("out", ("failed",), footers=False),
        timeout=90,
        lsl=True,
        slow=True,
    ),
]

LOST += [
    Fault(
        id="check-source-exits",
        what="check --seconds 20 of a source that ends a few seconds into it",
        argv=("check", "--eeg-stream", "{uid}-eeg", "--seconds", "20", "--json"),  # table: stderr
        setup=synth_source(duration=10.0),
        exit=1,
        check=check_said(r"delivered \d+\.\d s of the 20 s", 35.0),
        lsl=True,
        slow=True,
    ),
    Fault(
        id="check-nan-half-second",
        what="check of a stream with 0.5 s of NaN on one channel",
        argv=("check", "--eeg-stream", "{uid}-eeg", "--seconds", "4", "--json"),  # table: stderr
        setup=nan_source,
        exit=1,
        check=check_said(r"NaN .* on Cz \(0\.50 s\)", 25.0),
        lsl=True,
        slow=True,
    ),
]

LOST += [
    Fault(
        id="session-remote-no-errp",
        what="online session with [decoder] remote = true and no ErrP stream anywhere",
        argv=(
            "session",
            "--config",
            "{tmp}/c.toml",
            "--headless",
            "--mode",
            "online",
            "--model",
            "m.skops",
            "--out",
            "{tmp}/out",
        ),
        # the EEG is up before the session starts: a 3 s wait for the ErrP stream that never
        # comes is enough (the rows' 8 s allows for a source still starting)
        files={
            "c.toml": LIVE_SESSION.replace("resolve_timeout = 8.0", "resolve_timeout = 3.0")
            + "[decoder]\nremote = true\n"
        },
        setup=lambda ctx: (quick_model(ctx), synth_source(n_channels=16)(ctx)),
        exit=2,
        line=ONE_LINE + r"no LSL stream .*errp",
        check=no_folder("out"),
        timeout=90,
        lsl=True,
        slow=True,
    ),
]

LOST += [
    Fault(
        id="file-calibrate-stamped-at-half-rate",
        what="calibrate an XDF whose EEG declares 512 Hz but is stamped at 256 Hz",
        argv=(
            "calibrate",
            "half.xdf",
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
        ),
        setup=eeg_xdf("half.xdf", lambda n: 1000.0 + np.arange(n) / 256.0),
        exit=2,
        line=ONE_LINE + r"declares 512 Hz but its timestamps run at 256\.0 Hz",
        check=no_folder("m.skops"),
    ),
    Fault(
        id="file-calibrate-time-jumps-back",
        what="calibrate an XDF whose EEG timestamps jump back 30 s midway",
        argv=(
            "calibrate",
            "back.xdf",
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
        ),
        setup=eeg_xdf(
            "back.xdf", lambda n: 1000.0 + np.arange(n) / 512.0 - 30.0 * (np.arange(n) >= n // 2)
        ),
        exit=2,
        line=ONE_LINE + r"(jump back by 30|timestamps run at)",
        check=no_folder("m.skops"),
    ),
    Fault(
        id="file-calibrate-same-file-twice",
        what="calibrate FILE FILE (its epochs would count twice)",
        argv=(
            "calibrate",
            CAL,
            CAL,
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
        ),
        setup=calibration_fif,
        exit=2,
        line=ONE_LINE + r"given twice",
        check=no_folder("m.skops"),
    ),
]

LOST += [
    Fault(
        id="file-evaluate-model-twice",
        what="evaluate with a model listing FCz twice (checksum recomputed)",
        argv=("evaluate", "m.skops", "model_raw.fif", "--out", "e.json"),
        setup=tampered_model("twice"),
        exit=2,
        line=ONE_LINE + r"FCz more than once",
        check=no_folder("e.json"),
        slow=True,
    ),
    Fault(
        id="file-evaluate-model-unfitted",
        what="evaluate with a model holding an unfitted SVC (checksum recomputed)",
        argv=("evaluate", "m.skops", "model_raw.fif", "--out", "e.json"),
        setup=tampered_model("unfitted"),
        exit=2,
        line=ONE_LINE + r"cannot score epochs",
        check=no_folder("e.json"),
        slow=True,
    ),
    Fault(
        id="file-evaluate-model-foreign",
        what="evaluate with a model holding another model's classifier (checksum recomputed)",
        argv=("evaluate", "m.skops", "model_raw.fif", "--out", "e.json"),
        setup=tampered_model("foreign"),
        exit=2,
        line=ONE_LINE + r"cannot score epochs",
        check=no_folder("e.json"),
        slow=True,
    ),
]

LOST += [
    Fault(
        id="flag-session-interval-tiny",
        what="session --interval 1e-6",
        argv=(*SESSION_OUT, "--interval", "1e-6"),
        files={"c.toml": session_config("", "seed", "0")},
        exit=2,
        line=ONE_LINE + r"move_interval must be at least 0\.1 s",
        check=no_folder("out"),
    ),
    *[
        Fault(
            id=f"flag-export-bids-line-freq-{value}",
            what=f"export-bids --line-freq {value}",
            argv=(
                "export-bids",
                "small.xdf",
                "--bids-root",
                "bids",
                "--subject",
                "01",
                "--line-freq",
                value,
            ),
            setup=small_xdf,
            exit=2,
            line=ONE_LINE + r"line-freq .* not a mains frequency",
            check=no_folder("bids"),
        )
        for value in ("0", "-50", "1e308")
    ],
    Fault(
        id="flag-export-bids-run-negative",
        what="export-bids --run -1",
        argv=("export-bids", "small.xdf", "--bids-root", "bids", "--subject", "01", "--run", "-1"),
        setup=small_xdf,
        exit=2,
        line=ONE_LINE + r"--run -1 must be a positive",
        check=no_folder("bids"),
    ),
]

LOST += [
    Fault(
        id="file-export-bids-non-utc-tz",
        what="export-bids of a recording made with TZ=America/New_York (header -0500)",
        argv=("export-bids", "s.xdf", "--bids-root", "bids", "--subject", "01"),
        setup=session_xdf("s.xdf", tz="-0500"),
        exit=0,
        check=bids_written,
    ),
    Fault(
        id="file-export-bids-nan-move-id",
        what="export-bids of a session file whose ErrP stream has a NaN move id",
        argv=("export-bids", "s.xdf", "--bids-root", "bids", "--subject", "01"),
        setup=session_xdf("s.xdf", nan_id=True),
        exit=0,
        check=bids_written,
    ),
    Fault(
        id="file-export-bids-errp-3-channels",
        what="export-bids of a session file with a 3-channel ErrP stream",
        argv=("export-bids", "s.xdf", "--bids-root", "bids", "--subject", "01"),
        setup=session_xdf("s.xdf", errp_channels=3),
        exit=2,
        line=ONE_LINE + r"ErrP stream .* has 3 channels, not 2",
        check=no_folder("bids"),
    ),
    Fault(
        id="file-evaluate-online-errp-3-channels",
        what="evaluate --online of a session file with a 3-channel ErrP stream",
        argv=("evaluate", "m.skops", "s.xdf", "--online", "auto", "--out", "e.json"),
        setup=lambda ctx: (quick_model(ctx), session_xdf("s.xdf", errp_channels=3)(ctx)),
        exit=2,
        line=ONE_LINE + r"ErrP stream .* has 3 channels, not 2",
        check=no_folder("e.json"),
        slow=True,
    ),
    Fault(
        id="file-session-replay-errp-nan-id",
        what="session --mode replay of a session file whose ErrP stream has a NaN move id",
        argv=(
            "session",
            "--mode",
            "replay",
            "--recording",
            "s.xdf",
            "--model",
            "m.skops",
            "--out",
            "out",
        ),
        setup=lambda ctx: (quick_model(ctx), session_xdf("s.xdf", nan_id=True)(ctx)),
        exit=0,
        slow=True,
    ),
]

TRACEBACKS = [
    *[
        config_case(f"cfg-nul-in-{key}", section, key, value, key)
        for section, key, value in (
            ("streams", "prefix", '"rig\\u0000a"'),
            ("task", "trajectories_file", '"t\\u0000.toml"'),
            ("", "out", '"runs/a\\u0000b"'),
        )
    ],
    config_case("cfg-check-seconds-1e308", "check", "seconds", "1e308", "check.seconds"),
    config_case(
        "cfg-trajectories-dev-zero",
        "task",
        "trajectories_file",
        '"/dev/zero"',
        "not a regular file",
    ),
    Fault(
        id="flag-demo-speed-1e308",
        what="demo --speed 1e308",
        argv=("demo", "--headless", "--speed", "1e308", "--out", "{tmp}/out", "--prefix", "{uid}"),
        exit=2,
        line=ONE_LINE + r"speed of 1e\+308 is out of range",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-demo-speed-1e-300",
        what="demo --speed 1e-300",
        argv=("demo", "--headless", "--speed", "1e-300", "--out", "{tmp}/out", "--prefix", "{uid}"),
        exit=2,
        line=ONE_LINE + r"speed of 1e-300 is out of range",
        check=no_folder("out"),
        timeout=30,
    ),
    Fault(
        id="flag-session-speed-1e308",
        what="session --speed 1e308",
        argv=(*SESSION_OUT, "--speed", "1e308", "--clock-origin", "1"),
        files={"c.toml": session_config("", "seed", "0")},
        exit=2,
        line=ONE_LINE + r"speed",
        check=no_folder("out"),
    ),
    Fault(
        id="flag-replay-speed-1e-300",
        what="replay --speed 1e-300",
        argv=("replay", "small.xdf", "--speed", "1e-300", "--name", "{uid}"),
        setup=small_xdf,
        exit=2,
        line=ONE_LINE + r"speed of 1e-300 is out of range",
        timeout=30,
    ),
    Fault(
        id="flag-synth-srate-1e7",
        what="synth --srate 1e7",
        argv=("synth", "--name", "{uid}-eeg", "--srate", "1e7", "--duration", "2"),
        exit=2,
        line=ONE_LINE + r"--srate must be .* at most 8192 Hz",
        timeout=30,
    ),
    Fault(
        id="flag-simulate-jobs-1000",
        what="simulate --jobs 1000 for 2 runs",
        argv=(
            "simulate",
            "--runs",
            "2",
            "--jobs",
            "1000",
            "--max-iterations",
            "2",
            "--out",
            "{tmp}/out",
            "--no-progress",
        ),
        exit=0,
        timeout=90,
    ),
    Fault(
        id="file-replay-nominal-rate-negative",
        what="replay an XDF whose EEG declares -512 Hz",
        argv=("replay", "neg.xdf", "--name", "{uid}"),
        setup=odd_xdf("neg.xdf", -512.0, 4),
        exit=2,
        line=ONE_LINE + r"declares -512(\.0)? Hz, not a sampling rate",
    ),
    Fault(
        id="file-replay-nominal-rate-1e308",
        what="replay an XDF whose EEG declares 1e308 Hz",
        argv=("replay", "huge.xdf", "--name", "{uid}"),
        setup=odd_xdf("huge.xdf", 1e308, 4),
        exit=2,
        line=ONE_LINE + r"not a sampling rate",
    ),
    Fault(
        id="file-calibrate-eeg-0-channels",
        what="calibrate an XDF whose EEG stream has no channels",
        argv=(
            "calibrate",
            "zero.xdf",
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
        ),
        setup=odd_xdf("zero.xdf", 512.0, 0),
        exit=2,
        line=ONE_LINE + r"has no channels",
        check=no_folder("m.skops"),
    ),
    Fault(
        id="stream-session-eeg-0-channels",
        what="session whose EEG stream has no channels",
        argv=SESSION_OUT,
        files={"c.toml": LIVE_SESSION},
        setup=zero_channel_source,
        exit=2,
        line=ONE_LINE + r"has no channels",
        check=no_folder("out"),
        lsl=True,
    ),
    Fault(
        id="file-export-bids-truncated",
        what="export-bids --allow-truncated of an XDF cut in the middle of a chunk",
        argv=(
            "export-bids",
            "cut.xdf",
            "--bids-root",
            "bids",
            "--subject",
            "01",
            "--allow-truncated",
        ),
        setup=lambda ctx: (session_xdf("whole.xdf")(ctx), _truncate(ctx, "whole.xdf", "cut.xdf")),
        exit=0,
        check=bids_written,
    ),
    Fault(
        id="file-export-bids-ascii-terminal",
        what="export-bids into a non-ASCII folder with PYTHONIOENCODING=ascii",
        argv=("export-bids", "s.xdf", "--bids-root", "bids-\u00fc", "--subject", "01"),
        setup=session_xdf("s.xdf"),
        env={"PYTHONIOENCODING": "ascii"},
        exit=0,
    ),
    Fault(
        id="disk-export-bids-fsize",
        what="export-bids with a 100 kB file-size limit",
        argv=("export-bids", "s.xdf", "--bids-root", "bids", "--subject", "01"),
        setup=session_xdf("s.xdf"),
        fsize=100_000,
        exit=2,
        line=ONE_LINE + r"disk is full",
        check=lambda ctx, out: (
            "a partial EEG file in the dataset"
            if list((ctx.tmp / "bids").rglob("*_eeg.edf"))
            else None
        ),
    ),
    Fault(
        id="flag-calibrate-notch-1e6",
        what="calibrate --notch 1e6 (as --h-freq 1e6 is refused)",
        argv=(
            "calibrate",
            CAL,
            "--error-marker",
            "error",
            "--correct-marker",
            "correct",
            "--out",
            "m.skops",
            "--classifier",
            "lda",
            "--permutations",
            "0",
            "--notch",
            "1e6",
        ),
        setup=calibration_fif,
        exit=2,
        line=ONE_LINE + r"--notch 1e\+06 Hz must be more than 1 Hz below Nyquist",
        check=no_folder("m.skops"),
    ),
    Fault(
        id="file-export-bids-deep-marker",
        what="export-bids of an XDF with a marker of 100,000 '['",
        argv=("export-bids", "deep.xdf", "--bids-root", "bids", "--subject", "01"),
        setup=lambda ctx: small_xdf(ctx, "deep.xdf", marker="[" * 100_000),
        exit=0,
        check=bids_written,
    ),
]

SECURITY = [
    Fault(
        id="sec-rogue-streams-umask-000",
        what="another process publishes -labels/-errp/-moves/EEG of the session's names "
        "mid-session, under umask 000",
        argv=(*SESSION_OUT, "--headless", "--moves", "4", *BRISK, "--truth-stream", TRUTH),
        files={"c.toml": LIVE_SESSION},
        setup=rogue_streams,
        umask=0,
        exit=0,
        check=only_own_streams_private,
        timeout=90,
        lsl=True,
        slow=True,
    ),
    Fault(
        id="sec-record-overwrite-symlink",
        what="record --overwrite r.xdf where r.xdf is a symbolic link to another file",
        argv=("record", "r.xdf", "--match", "^{uid}-none$", "--wait", "0.5", "--overwrite"),
        setup=lambda ctx: (
            (ctx.tmp / "target.txt").write_text("someone else's file\n"),
            (ctx.tmp / "r.xdf").symlink_to(ctx.tmp / "target.txt"),
        ),
        exit=2,
        line=ONE_LINE + r"no matching LSL stream",
        check=link_target_untouched,
    ),
    Fault(
        id="sim-out-holds-results",
        what="simulate --out a folder with an earlier run's results (no --overwrite)",
        argv=("simulate", "--runs", "1", "--jobs", "1", "--out", "{tmp}/out", "--no-progress"),
        files={"out/summary.json": '{{"earlier": true}}\n'},
        exit=2,
        line=ONE_LINE + r"already holds files.*--overwrite",
        check=simulate_results_untouched,
    ),
]

#: Every case, in the order ``tests/faults/table.py`` prints them.
CASES = CONFIG + FILES + DISK + SIGNALS + STREAMS + SESSIONS + SECURITY + LOST + TRACEBACKS

assert len({c.id for c in CASES}) == len(CASES)
assert SHARED_DATA.name == "data"
