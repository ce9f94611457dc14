"""``errp-irl demo --headless --fast``, short: the live loop with LSL at its edges, its recording
replayed through the same SessionLoop to the online decisions.

The learning itself is tested offline (``test_closed_loop.py``); this smoke test keeps the
real-time runner, the outlets, the recorder and the replay honest on real LSL.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.cli import main

pytestmark = [pytest.mark.lsl, pytest.mark.slow]


def test_demo_fast_headless_records_and_replays(tmp_path: Path, source_id: str) -> None:
    out = tmp_path / "demo"
    config = tmp_path / "demo.toml"
    config.write_text(
        "[task]\ncalibration_moves = 50\ncalibration_errors = 15\n[decoder]\npermutations = 0\n"
        "[pacing]\nmove_interval = 1.0\niteration_pause = 0.75\nlead_in = 2.0\n"
        "[irl]\nmax_iterations = 2\n"
    )
    prefix = source_id.replace("_", "-")
    argv = ["demo", "--headless", "--fast", "--out", str(out), "--prefix", prefix]
    assert main([*argv, "--config", str(config)]) == 0
    s = json.loads((out / "summary.json").read_text())

    assert s["calibration"]["calibrated_on"].endswith("recording.xdf")
    assert s["ending"] in ("converged", "not-converged") and s["irl_iterations"] >= 1
    assert s["unaccounted_moves"] == [] and s["truth_moves"] == s["moves"] > 0
    assert s["decoded_moves"] + s["undecoded_moves"] == s["moves"]
    # Latency on the 4x timeline and on the wall clock, both reported, never negative.
    assert s["clock_speed"] == 4.0 and s["latency_ms_min"] >= 0.0
    assert s["latency_wall_ms_p99"] == pytest.approx(s["latency_ms_p99"] / 4.0)
    assert s["wall_seconds"] < s["timeline_seconds"] / 2

    online = out / "online"
    for name in ("recording.xdf", "agent_log.jsonl", "session.png", "summary.json"):
        assert (online / name).stat().st_size > 0
    events = [json.loads(line) for line in (online / "agent_log.jsonl").read_text().splitlines()]
    assert sum(e["event"] == "move" for e in events) == s["moves"]
    assert sum(e["event"] == "decision" for e in events) == s["moves"]

    # The online recording replays through the same SessionLoop to the same decisions.
    replay_dir = tmp_path / "replay"
    argv = ["session", "--mode", "replay", "--recording", str(online / "recording.xdf")]
    assert main([*argv, "--model", str(out / "model.skops"), "--out", str(replay_dir)]) == 0
    report = json.loads((replay_dir / "replay.json").read_text())
    assert report["started_at_decoder_start"]
    assert report["compared"] == s["decoded_moves"]
    assert report["max_abs_difference"] < 1e-9
    assert report["threshold_disagreements"] == [] and report["only_online"] == []

    # Every mode writes the same summary keys: the live blocks, the demo, the replay and the
    # offline simulation fill one SessionSummary.
    from dataclasses import replace

    from app.config import SessionConfig
    from app.session.closed_loop import simulate_run

    config = SessionConfig()
    config = replace(
        config,
        task=replace(config.task, calibration_moves=40),
        decoder=replace(config.decoder, permutations=0),
        irl=replace(config.irl, max_iterations=2),
    )
    simulated = simulate_run(config, snr=2.0, n_channels=16)
    schemas = {
        "demo": set(s),
        "live online block": set(json.loads((online / "summary.json").read_text())),
        "live calibration block": set(
            json.loads((out / "calibration" / "summary.json").read_text())
        ),
        "replay": set(report["summary"]),
        "offline simulation": set(simulated),
    }
    assert all(keys == schemas["demo"] for keys in schemas.values()), schemas
    assert report["summary"]["mode"] == "replay" and simulated["mode"] == "online"
