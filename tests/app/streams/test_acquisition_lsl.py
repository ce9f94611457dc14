"""Synthetic subject → acquisition over real LSL on loopback: no lost sample, loss and
resume, dropped-sample detection, clear errors."""

from __future__ import annotations

import time

import numpy as np
import pylsl
import pytest
from waiting import wait_until

from app.errors import UserError
from app.streams.clock import StreamClock
from app.streams.info import stream_info
from app.streams.receivers import MarkerReceiver, StreamReceiver
from app.synth.subject import INDEX_CHANNEL, SyntheticSubject

pytestmark = pytest.mark.lsl


def _subject(source_id: str, **kw) -> SyntheticSubject:
    kw.setdefault("open_loop", True)
    return SyntheticSubject(
        np.random.default_rng(0),
        name=f"synth-{source_id[-8:]}",
        source_id=source_id,
        index_channel=True,
        **kw,
    )


def _no_lost_sample(source_id: str, seconds: float, speed: float = 1.0) -> None:
    clock = StreamClock(speed)
    subject = _subject(source_id, duration=seconds, clock=clock, n_channels=32)
    subject.start()
    with StreamReceiver(
        source_id=source_id, index_channel=INDEX_CHANNEL, bufsize=seconds + 5, clock=clock
    ) as rx:
        assert rx.ch_names[:2] == ["Fp1", "Fp2"] and rx.ch_names[-1] == INDEX_CHANNEL
        assert rx.sfreq == 512.0 and rx.units[0] == "microvolts"
        assert subject.join(timeout=seconds / speed + 10)
        n = subject.n_pushed
        # samples pushed before the inlet connected are not sent to it (LSL semantics)
        assert wait_until(lambda: rx.n_samples and rx.get_data()[0][-1, -1] == n - 1, 5.0)
        data, ts = rx.get_data()
        rx.check()
        assert rx.gaps == [] and rx.n_missing == 0
    assert n == int(seconds * 512) + 1
    first = int(data[-1, 0])
    assert first < n // 2  # connected early: most of the stream was received
    np.testing.assert_array_equal(data[-1], np.arange(first, n))
    # dejittered, clock-corrected timestamps: one sample period apart
    np.testing.assert_allclose(np.diff(ts), 1 / 512, rtol=1e-3)
    assert abs(ts[0] - (subject.t0 + first / 512)) < 0.01
    # EEG in microvolts, not a flat line
    assert 3 < float(np.std(data[:32])) < 100


def test_synth_to_acquisition_no_lost_sample_short(source_id):
    _no_lost_sample(source_id, 4.0)


def test_synth_accelerated_clock_no_lost_sample(source_id):
    # 20 timeline seconds in ~2 wall seconds (engineer D's demo --fast)
    _no_lost_sample(source_id, 20.0, speed=10.0)


@pytest.mark.slow
def test_synth_to_acquisition_no_lost_sample_10s(source_id):
    # The long real-time run: 10 s spans five of liblsl's clock-offset updates (every 2 s,
    # tuning.TimeUpdateInterval) and 2.5 times the short run, so a correction or a pacing drift
    # that shows only after the first seconds breaks the one-period spacing or the count; the
    # accelerated run above covers a long timeline (20 s) in little wall time.
    _no_lost_sample(source_id, 10.0)


def test_outlet_vanishing_and_returning(source_id):
    events = []
    with _subject(source_id) as first:
        rx = StreamReceiver(
            source_id=source_id, index_channel=INDEX_CHANNEL, on_event=events.append
        ).connect()
        assert rx.wait_for_samples(256, timeout=5.0)
    # the outlet is gone: the caller is told at once
    assert wait_until(lambda: rx.status == "lost", 3.0)
    assert any(e.kind == "lost" for e in events)
    assert not rx.connected
    n_before = rx.n_samples
    time.sleep(0.3)  # a real interruption, so the gap has a length
    with _subject(source_id) as second:
        assert wait_until(lambda: rx.status == "connected", 10.0)
        assert rx.wait_for_samples(n_before + 256, timeout=5.0)
        rx.check()
        assert [e.kind for e in events if e.kind in ("lost", "resumed")] == ["lost", "resumed"]
    (gap,) = rx.gaps
    assert gap.reason == "stream lost"
    assert gap.stop - gap.start > 0.25
    assert gap.n_missing == pytest.approx((gap.stop - gap.start) * 512, abs=3)
    assert any(e.kind == "gap" and e.gap == gap for e in events)
    assert first.n_pushed > 0 and second.n_pushed > 0
    rx.disconnect()
    assert rx.status == "stopped"


@pytest.mark.parametrize("dejitter", [False, True])
def test_dropped_samples_are_counted(source_id, dejitter):
    info = stream_info("dropper", "EEG", ["C3", "C4", "idx"], 250.0, source_id)
    outlet = pylsl.StreamOutlet(info)
    with StreamReceiver(source_id=source_id, index_channel="idx", dejitter=dejitter) as rx:
        assert wait_until(outlet.have_consumers, 5.0)
        t0 = pylsl.local_clock()
        idx = np.r_[np.arange(0, 50), np.arange(57, 100)].astype(np.float32)
        data = np.stack([np.zeros_like(idx), np.ones_like(idx), idx], axis=1)
        outlet.push_chunk(data, [t0 + i / 250 for i in idx])
        assert rx.wait_for_samples(len(idx), timeout=5.0)
        assert wait_until(lambda: rx.gaps, 1.0)
    (gap,) = rx.gaps
    assert (gap.n_missing, gap.reason) == (7, "dropped")
    if not dejitter:  # liblsl's dejittering spreads a jump over its smoothing half-time
        assert gap.stop - gap.start == pytest.approx(8 / 250, abs=2e-3)


def test_worker_error_reaches_caller(source_id):
    with _subject(source_id):
        rx = StreamReceiver(source_id=source_id).connect()
        assert rx.wait_for_samples(10, timeout=5.0)
    assert wait_until(lambda: rx.status == "lost", 3.0)
    # the stream comes back with another channel count: the worker cannot go on
    with _subject(source_id, n_channels=16):
        assert wait_until(lambda: rx.status == "failed", 10.0)
        with pytest.raises(UserError, match="another shape"):
            rx.get_data()
        with pytest.raises(UserError, match="another shape"):
            rx.disconnect()


def test_missing_stream_is_one_clear_user_error(source_id):
    with pytest.raises(UserError, match=r"no LSL stream with .*source_id=.*found within 0.3 s"):
        StreamReceiver(source_id=source_id, timeout=0.3).connect()


def test_marker_receiver_and_string_check(source_id):
    with _subject(source_id, interval=(0.2, 0.3)) as subject:
        with pytest.raises(UserError, match="string stream"):
            StreamReceiver(source_id=f"{source_id}-truth", stype=None).connect()
        with MarkerReceiver(source_id=f"{source_id}-truth") as mk:
            assert mk.wait_for_markers(3, timeout=10.0)
            got = mk.read_new()
            assert mk.read_new() == [] or mk.n_markers > len(got)
    labels = {e.timestamp: ("error" if e.error else "correct") for e in subject.truth}
    for ts, text in got:
        # same host: clock correction is at most a few tens of microseconds
        match = min(labels, key=lambda t: abs(t - ts))
        assert abs(match - ts) < 1e-3 and labels[match] == text


_CTRL_C_SCRIPT = """
import signal, sys, numpy as np
# A child of a shell's background job starts with SIGINT ignored: ask for Ctrl-C explicitly.
signal.signal(signal.SIGINT, signal.default_int_handler)
from app.streams.receivers import StreamReceiver
from app.synth.subject import SyntheticSubject
sid = sys.argv[1]
try:
    with SyntheticSubject(np.random.default_rng(0), name="ctrlc-" + sid[-8:], source_id=sid,
                          open_loop=True, n_channels=16):
        with StreamReceiver(source_id=sid) as rx:
            rx.wait_for_samples(100, timeout=10.0)
            print("ready", flush=True)
            while True:
                rx.wait_for_samples(rx.n_samples + 1, timeout=1.0)
except KeyboardInterrupt:
    print("stopped", rx.status, rx.n_samples > 100, flush=True)
"""


def test_ctrl_c_stops_cleanly(source_id):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-c", _CTRL_C_SCRIPT, source_id],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdout.close()
    assert proc.returncode == 0
    assert out.strip() == "stopped stopped True"
