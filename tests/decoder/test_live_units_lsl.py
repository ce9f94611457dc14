"""Live units over real LSL: a µV, a mV and a V stream of the same EEG give the same P(error)."""

from __future__ import annotations

import numpy as np
import pylsl
import pytest
from waiting import wait_until

from app.session.decoding import InProcessDecoder
from app.session.eeg import ReceiverSource
from app.streams.clock import StreamClock
from app.streams.info import stream_info
from app.streams.receivers import StreamReceiver
from decoder.dataset import marker_samples

pytestmark = pytest.mark.lsl

SFREQ = 256.0


@pytest.fixture(scope="module")
def live_model_and_test(model_and_test):
    """The shared model (tests/decoder/conftest.py) and 24 s of its held-out EEG: the test
    block is streamed at the pace of a 16x session clock, three times."""
    model, test = model_and_test
    return model, test.copy().crop(0.0, 24.0)


def _decode_over_lsl(model, test, unit, factor, source_id):
    names = list(test.ch_names)
    info = stream_info(f"eeg-{unit}", "EEG", names, SFREQ, f"{source_id}-{unit}",
                       channel_format="double64", units=unit)  # fmt: skip
    outlet = pylsl.StreamOutlet(info, chunk_size=32, max_buffered=120)
    # A source stamps no sample ahead of the session's clock (the receiver takes that for a
    # clock set forward): the block is paced on a session clock, here 16x (1.5 s of wall time a
    # stream); the units' claim does not depend on the pace.
    clock = StreamClock(16.0)
    rx = StreamReceiver(source_id=f"{source_id}-{unit}", bufsize=90.0, clock=clock,
                        dejitter=False).connect()  # fmt: skip
    try:
        eeg = ReceiverSource(rx, clock)
        assert eeg.units == [unit] * len(names)
        events = []
        dec = InProcessDecoder(
            model, eeg.ch_names, eeg.sfreq, stream=eeg.name, decision_timeout=1e9,
            units=eeg.units, on_event=events.append,
        )  # fmt: skip
        data = (test.get_data() * 1e6 * factor).T  # (n, ch) in the stream's unit
        assert outlet.wait_for_consumers(10.0)  # samples pushed before that are not sent
        t0 = clock.now()
        stamps = t0 + np.arange(len(data)) / SFREQ
        for a in range(0, len(data), 64):
            clock.sleep_until(float(stamps[min(a + 63, len(data) - 1)]))
            outlet.push_chunk(data[a : a + 64].tolist(), stamps[a : a + 64].tolist())
        # the receiver pulls in ~0.1 s chunks, a few times real time
        assert wait_until(lambda: rx.n_samples >= len(data), 60.0), rx.n_samples
        got, ts = eeg.read()
        assert got.shape == (len(names), len(data))
        dec.push(got, ts)
        for label in ("error", "correct"):
            for s in marker_samples(test, label):
                dec.show(int(s), float(ts[s]))
        out = {d.move_id: d.p_error for d in dec.poll(float(ts[-1]))}
        return out, events
    finally:
        rx.disconnect()
        del outlet


def test_uv_mv_v_streams_give_the_same_p_error(live_model_and_test, source_id):
    model, test = live_model_and_test
    ref, ev = _decode_over_lsl(model, test, "microvolts", 1.0, source_id)
    decided = [k for k, p in ref.items() if p is not None]
    assert len(decided) >= 6 and not [e for e in ev if e["event"] == "warning"]
    for unit, factor in (("millivolts", 1e-3), ("V", 1e-6)):
        got, ev = _decode_over_lsl(model, test, unit, factor, source_id)
        np.testing.assert_allclose([got[k] for k in decided], [ref[k] for k in decided],
                                   atol=1e-9)  # fmt: skip
        assert not [e for e in ev if e["event"] == "warning"]


def test_stream_stating_the_wrong_unit_is_warned_at_session_start(live_model_and_test, source_id):
    model, test = live_model_and_test
    # volts on the wire, but the description says microvolts: a real amplifier misconfigured
    _, events = _decode_over_lsl(model, test, "microvolts", 1e-6, f"{source_id}-wrong")
    warnings = [e["message"] for e in events if e["event"] == "warning"]
    assert len(warnings) == 1 and "too small for EEG" in warnings[0] and "\n" not in warnings[0]
