"""The live decoder is an ErrP source: the agent's own driver runs on it over real LSL."""

from __future__ import annotations

import numpy as np
import pytest

from agent.demonstrations import load_trajectory
from agent.errp_source import ErrPSource
from agent.gridworld import GridWorld
from agent.online import OnlineIRL, run_online
from app.clock import StreamClock
from app.session.decoding import DecoderService
from app.session.feeds import ReceiverFeed
from app.session.live_source import LiveErrPSource
from app.synth.subject import SyntheticSubject

pytestmark = pytest.mark.lsl


def test_agent_driver_runs_on_live_decoded_errps(source_id: str) -> None:
    from app.acquisition import StreamReceiver
    from app.synth.signal import simulate_calibration_raw
    from decoder.calibration import calibrate

    prefix = source_id.replace("_", "-")
    raw = simulate_calibration_raw(300.0, np.random.default_rng(3), snr=2.0)
    model, _ = calibrate([raw], "error", "correct", classifier="lda")
    clock = StreamClock(4.0)
    world = GridWorld()
    demo = load_trajectory(1, world)
    source = LiveErrPSource(
        clock,
        world,
        moves_stream=f"{prefix}-moves",
        errp_stream=f"{prefix}-errp",
        agent_stream=None,
        labels_stream=None,
        source_id=prefix,
        decision_timeout=3.0,
    )
    assert isinstance(source, ErrPSource)
    subject = SyntheticSubject(
        np.random.default_rng(4),
        name=f"{prefix}-synth",
        clock=clock,
        moves_stream=f"{prefix}-moves",
        chunk_seconds=0.002,
        source_id=f"{prefix}-eeg",
        snr=2.0,
    ).start()
    receiver = StreamReceiver(name=f"{prefix}-synth", bufsize=30.0, timeout=10.0, clock=clock)
    receiver.connect()
    decoder = None
    try:
        decoder = DecoderService(
            model,
            ReceiverFeed(receiver, clock),
            clock,
            moves_stream=f"{prefix}-moves",
            errp_stream=f"{prefix}-errp",
            source_id=prefix,
        )
        decoder.connect(10.0)
        decoder.start()
        source.connect(10.0)
        assert subject.connected_to_agent.wait(10.0)
        clock.sleep(3.0)  # let the causal filter settle
        irl = OnlineIRL(world, [demo], rng=np.random.default_rng(0), max_iterations=2)
        result = run_online(irl, source)
        decoder.check()
    finally:
        if decoder is not None:
            decoder.stop()
        receiver.disconnect()
        subject.stop()

    assert result.iterations == 2
    assert result.watched_moves > 0 and result.undecoded_moves == 0
    # Every move the driver asked about was decoded live and matched by its id.
    published = decoder.published
    truth = {e.move_id: e.error for e in subject.truth if e.move_id is not None}
    assert set(truth) == set(published)
    p = np.array([published[m].p_error for m in sorted(truth)])
    y = np.array([truth[m] for m in sorted(truth)])
    assert y.any() and not y.all()
    from sklearn.metrics import roc_auc_score

    assert roc_auc_score(y, p) > 0.8  # errors look like errors
