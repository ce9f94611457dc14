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
        # 40 moves, 13 of them errors: 10 epochs a class is what calibration needs, so a move or
        # two lost to a stall on a loaded machine still leaves it a model (this test checks the
        # loop and the replay, not how good the model is).
        "[task]\ncalibration_moves = 40\ncalibration_errors = 13\n[decoder]\npermutations = 0\n"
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


def _demo_config(tmp_path: Path) -> Path:
    config = tmp_path / "demo.toml"
    config.write_text(
        "[task]\ncalibration_moves = 60\ncalibration_errors = 18\n[decoder]\npermutations = 0\n"
        "[pacing]\nmove_interval = 1.0\niteration_pause = 0.75\nlead_in = 2.0\n"
        "[irl]\nmax_iterations = 2\n"
    )
    return config


def test_demo_on_the_recorded_subject(tmp_path: Path, source_id: str) -> None:
    """``demo --subject-recordings``: the live loop plays real epochs (here of a generated
    recording, so the test runs anywhere) from the calibration pool in the calibration block
    and from the online pool online; the decoder calibrated on the first scores the second."""
    import numpy as np

    from app.synth.signal import simulate_calibration_raw

    path = tmp_path / "subject_raw.fif"
    raw = simulate_calibration_raw(400.0, np.random.default_rng(9), n_channels=16, sfreq=256.0,
                                   snr=2.0)  # fmt: skip
    raw.save(path, verbose="error")
    out = tmp_path / "demo"
    prefix = source_id.replace("_", "-")
    # At 8x, not --fast's 4x (the first test's): 60 recorded moves in under 8 s of wall time.
    argv = ["demo", "--headless", "--speed", "8", "--out", str(out), "--prefix", prefix,
            "--config", str(_demo_config(tmp_path)), "--subject-recordings", str(path),
            "--error-marker", "error", "--correct-marker", "correct"]  # fmt: skip
    assert main(argv) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["synthetic_subject"] is None
    rec = s["recorded_subject"]
    assert rec["channels"] == 16 and rec["sfreq"] == 256.0
    cal, online = rec["pools"]["calibration"], rec["pools"]["online"]
    assert cal["played_error"] + cal["played_correct"] == s["calibration"]["moves"] == 60
    assert cal["played_error"] == s["calibration"]["truth_errors"]
    assert online["played_error"] + online["played_correct"] == s["moves"] > 0
    assert s["calibration"]["cv_auc"] > 0.75
    # the recorded EEG went out on LSL and into the block's recording
    assert s["calibration"]["calibrated_on"].endswith("recording.xdf")
    assert s["unaccounted_moves"] == [] and s["truth_moves"] == s["moves"]


def test_demo_recorded_subject_flags_are_one_line_errors(tmp_path: Path, capsys) -> None:
    base = ["demo", "--headless", "--out", str(tmp_path / "d")]
    assert main([*base, "--subject-recordings", str(tmp_path / "none.fif"),
                 "--error-marker", "2", "--correct-marker", "1"]) == 2  # fmt: skip
    assert "recording not found" in capsys.readouterr().err
    assert main([*base, "--error-marker", "2"]) == 2
    assert "go with --subject-recordings" in capsys.readouterr().err
    assert main([*base, "--subject-recordings", "x.fif", "--error-marker", "2",
                 "--correct-marker", "1", "--snr", "2"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert "--snr and --channels are the synthetic subject's" in err and "\n" not in err
