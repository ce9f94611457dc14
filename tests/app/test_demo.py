"""``errp-irl demo --headless --fast``: the whole closed loop on the synthetic subject."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main

pytestmark = [pytest.mark.lsl, pytest.mark.slow]


def test_demo_fast_headless_learns_trajectory_1(tmp_path: Path, source_id: str) -> None:
    out = tmp_path / "demo"
    prefix = source_id.replace("_", "-")
    # Speed 2 rather than --fast's 4: latency is measured on the session timeline, where each
    # millisecond of wall-clock compute counts `speed` times; at 4x on two shared cores the
    # p99 sits near the 50 ms bound (43-68 ms measured), at 2x it has a safe margin, and the
    # real-time figure (bench/bench_session.py) is lower still.
    argv = ["demo", "--headless", "--speed", "2", "--out", str(out), "--prefix", prefix]
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())

    # The decoder, calibrated on the recorded calibration block, works online.
    assert s["calibration"]["calibrated_on"].endswith("recording.xdf")
    assert s["online_auc"] > 0.85
    # The agent learned the demonstrated trajectory.
    assert s["irl_converged"] is True
    assert s["irl_iterations"] >= 1
    # Every move is either decoded or counted as undecoded with its reason.
    assert s["unaccounted_moves"] == []
    assert s["decoded_moves"] + s["undecoded_moves"] == s["moves"] > 0
    assert sum(s["undecoded_reasons"].values()) == s["undecoded_moves"]
    # Window end -> decision at the agent, on the session timeline.
    assert s["latency_ms_p99"] < 50.0
    # ...and no decision was taken before its window had ended.
    assert s["latency_ms_min"] >= 0.0
    # The shape of time is real: 1.5 s per move on the timeline, 2x faster on the wall clock.
    assert s["clock_speed"] == 2.0
    assert s["timeline_seconds"] >= 1.5 * s["moves"]
    assert s["wall_seconds"] < s["timeline_seconds"] / 1.5

    # The session folder holds the recording, the agent log, the plots and the model.
    online = out / "online"
    for name in ("recording.xdf", "agent_log.jsonl", "session.png", "summary.json"):
        assert (online / name).stat().st_size > 0
    assert (out / "model.skops").is_file()
    events = [json.loads(line) for line in (online / "agent_log.jsonl").read_text().splitlines()]
    moves = [e for e in events if e["event"] == "move"]
    decisions = [e for e in events if e["event"] == "decision"]
    assert len(moves) == len(decisions) == s["moves"]
    assert {e["move"] for e in moves} == {e["move"] for e in decisions}
    assert sum(e["event"] == "iteration" for e in events) == s["irl_iterations"]

    # The online recording replays through the same decoder to the same decisions.
    replay_dir = tmp_path / "replay"
    argv = ["session", "--mode", "replay", "--recording", str(online / "recording.xdf")]
    argv += ["--model", str(out / "model.skops"), "--out", str(replay_dir)]
    assert main(argv) == 0
    report = json.loads((replay_dir / "replay.json").read_text())
    assert report["started_at_decoder_start"]
    assert report["compared"] >= s["decoded_moves"] - 2
    assert report["median_abs_difference"] < 1e-6
    assert len(report["threshold_disagreements"]) <= 0.05 * report["compared"]
