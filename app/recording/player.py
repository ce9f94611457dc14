"""Replay a recording over LSL as if it were live.

* XDF: every stream with samples (numeric and string), clock offsets applied and timestamps
  dejittered by pyxdf (which also handles clock resets); each outlet keeps the stream's
  type, channel count, rate, format and channel labels/units/types. Streams without a
  single sample are skipped (and said so).
* FIF, EDF/BDF/GDF, BrainVision, EEGLAB and the muselsl/eeg-notebooks CSV: read with
  :func:`decoder.readers.read_recording`; the data becomes an ``EEG`` stream in microvolts
  and the annotations a ``Markers`` string stream.

Timing: sample times keep their original spacing relative to the first sample of the file.
With ``speed != 1`` the replay runs on a :class:`~app.streams.clock.StreamClock` of that speed, so
the stamps stay true to the nominal rate on the accelerated timeline (like ``errp-irl synth
--clock-speed``). ``loop`` starts over after the end, timestamps still increasing.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pylsl

from app.errors import UserError
from app.recording.session_file import ReplayStream, read_xdf_streams
from app.streams.clock import StreamClock
from app.streams.info import stream_info

_MARKERS = "Markers"


def read_mne_streams(path: Path) -> list[ReplayStream]:
    """The EEG of a non-XDF recording and its annotations as a marker stream."""
    from decoder.errors import DecoderInputError
    from decoder.readers import read_recording

    try:
        raw = read_recording(path)
    except DecoderInputError as exc:
        raise UserError(str(exc)) from None
    sfreq = float(raw.info["sfreq"])
    types = raw.get_channel_types()
    data = raw.get_data().T
    # MNE holds volts for electrophysiology; LSL EEG is microvolts by convention
    volts = np.array([t in ("eeg", "eog", "ecg", "emg", "seeg", "ecog") for t in types])
    data = np.where(volts[None, :], data * 1e6, data).astype(np.float32)
    t0 = raw.first_time
    ts = t0 + np.arange(raw.n_times) / sfreq
    eeg = ReplayStream(
        name=path.stem,
        type="EEG",
        ch_names=list(raw.ch_names),
        units=["microvolts" if v else "" for v in volts],
        ch_types=[t.upper() for t in types],
        sfreq=sfreq,
        channel_format="float32",
        source_id=path.name,
        timestamps=ts,
        data=data,
    )
    streams = [eeg]
    ann = raw.annotations
    if len(ann):
        onsets = np.asarray(ann.onset, dtype=float)
        # with an orig_time, onsets count from meas_date like first_time; without, from
        # the first sample
        if ann.orig_time is None:
            onsets = onsets + t0
        order = np.argsort(onsets, kind="stable")
        streams.append(
            ReplayStream(
                name=f"{path.stem}-markers",
                type=_MARKERS,
                ch_names=["marker"],
                units=[""],
                ch_types=[_MARKERS],
                sfreq=0.0,
                channel_format="string",
                source_id=f"{path.name}-markers",
                timestamps=onsets[order],
                data=[[str(ann.description[i])] for i in order],
            )
        )
    return streams


def read_streams(path: str | Path, skipped: list[str] | None = None) -> list[ReplayStream]:
    """Every replayable stream of a recording (see the module docstring).

    ``skipped``, when given, receives the names of streams without samples.

    Raises
    ------
    UserError
        Missing, unknown, damaged or empty file: one line saying what is wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"recording not found: {path}")
    if path.suffix.lower() == ".xdf":
        streams, empty = read_xdf_streams(path)
        if skipped is not None:
            skipped.extend(empty)
        if not streams:
            which = f" ({', '.join(repr(e) for e in empty)})" if empty else ""
            raise UserError(f"{path.name}: no stream holds a sample{which}: nothing to replay")
    else:
        streams = read_mne_streams(path)
    return streams


class Replayer:
    """Push recorded streams to LSL outlets at their original relative timing.

    Parameters
    ----------
    streams : list of ReplayStream
        From :func:`read_streams`.
    speed : float
        Playback speed; stamps are on a :class:`StreamClock` of this speed.
    loop : bool
        Start over at the end (until :meth:`stop`).
    prefix : str | None
        Stream names become ``{prefix}-{name}``.
    source_prefix : str
        Source ids become ``{source_prefix}-{original source id or name}``.
    clock : StreamClock | None
        Explicit timeline (overrides ``speed``), e.g. to share a session's origin.
    chunk_seconds : float
        Wall-clock period of pushes.
    """

    def __init__(
        self,
        streams: list[ReplayStream],
        *,
        speed: float = 1.0,
        loop: bool = False,
        prefix: str | None = None,
        source_prefix: str = "errp-irl-replay",
        clock: StreamClock | None = None,
        chunk_seconds: float = 0.02,
    ) -> None:
        if not speed > 0:
            raise UserError(f"--speed must be > 0, got {speed}")
        if not streams:
            raise UserError("nothing to replay")
        self.streams = streams
        self.clock = clock or StreamClock(speed)
        self.loop = loop
        self.prefix = prefix
        self.source_prefix = source_prefix
        self.chunk_seconds = chunk_seconds
        self.t_first = min(float(s.timestamps[0]) for s in streams)
        self.duration = max(float(s.timestamps[-1]) for s in streams) - self.t_first
        self.n_pushed = [0] * len(streams)
        self.n_loops = 0
        self.start_time: float | None = None
        self._outlets: list[pylsl.StreamOutlet] = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None

    def out_name(self, stream: ReplayStream) -> str:
        """Name of the outlet replaying ``stream``."""
        return f"{self.prefix}-{stream.name}" if self.prefix else stream.name

    def out_source_id(self, stream: ReplayStream) -> str:
        """Source id of the outlet replaying ``stream``."""
        return f"{self.source_prefix}-{stream.source_id or stream.name}"

    def open(self) -> Replayer:
        """Create the outlets (so inlets can connect before playback starts)."""
        if self._outlets:
            return self
        for s in self.streams:
            info = stream_info(
                self.out_name(s),
                s.type,
                s.ch_names,
                s.sfreq,
                self.out_source_id(s),
                channel_format=s.channel_format,
                units=s.units,
                ch_types=s.ch_types,
                model="errp-irl replay",
            )
            self._outlets.append(pylsl.StreamOutlet(info, max_buffered=360))
        return self

    def wait_for_consumers(self, timeout: float) -> bool:
        """Block until every outlet has an inlet connected; False on timeout."""
        self.open()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(o.have_consumers() for o in self._outlets):
                return True
            time.sleep(0.01)
        return False

    def start(self) -> Replayer:
        """Open the outlets if needed and start playback in a worker thread."""
        self.open()
        if self._thread is not None:
            raise RuntimeError("already playing")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop playback, remove the outlets, re-raise a worker error."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._outlets = []
        self.check()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the end of the recording; True when playback finished."""
        if self._thread is not None:
            self._thread.join(timeout)
        self.check()
        return self._thread is None or not self._thread.is_alive()

    def check(self) -> None:
        """Re-raise an exception that ended the worker."""
        if self._error is not None:
            raise RuntimeError(f"replay failed: {self._error!r}") from self._error

    def __enter__(self) -> Replayer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        try:
            self._play()
        except BaseException as exc:  # handed to the caller by check()
            self._error = exc

    def _play(self) -> None:
        # a loop lasts the recording plus one sample period of the fastest stream
        rates = [s.sfreq for s in self.streams if s.sfreq > 0]
        period = self.duration + (1.0 / max(rates) if rates else 0.1)
        self.start_time = base = self.clock.now() + 0.05
        while not self._stop.is_set():
            pos = [0] * len(self.streams)
            offset = base - self.t_first
            while not self._stop.is_set():
                now = self.clock.now()
                done = True
                for k, (s, outlet) in enumerate(zip(self.streams, self._outlets, strict=True)):
                    stop = int(np.searchsorted(s.timestamps, now - offset, side="right"))
                    if stop > pos[k]:
                        stamps = (s.timestamps[pos[k] : stop] + offset).tolist()
                        outlet.push_chunk(s.data[pos[k] : stop], stamps)
                        self.n_pushed[k] += stop - pos[k]
                        pos[k] = stop
                    done = done and pos[k] >= s.n_samples
                if done:
                    break
                time.sleep(self.chunk_seconds)
            if not self.loop or self._stop.is_set():
                return
            self.n_loops += 1
            base += period
