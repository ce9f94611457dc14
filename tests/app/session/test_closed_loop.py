"""The whole closed loop offline: synthetic subject → calibrated decoder → online IRL, through
the same SessionLoop as a live session, on a simulated clock (no LSL, no waiting)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from app.cli import main
from app.config import SessionConfig, override
from app.errors import UserError
from app.session.closed_loop import run_sweep, simulate_run

#: Figures that depend on the wall clock (everything else must repeat to the bit).
WALL_KEYS = {
    "wall_seconds",
    "cpu_seconds",
    "speed_factor",
    "speed_factor_cpu",
    "decision_compute_ms_p50",
}


def _without_wall(summary: dict) -> dict:
    out = {k: v for k, v in summary.items() if k not in WALL_KEYS}
    out["calibration"] = {
        k: v for k, v in summary["calibration"].items() if k != "calibration_seconds"
    }
    return out


def test_closed_loop_learns_trajectory_1_offline(tmp_path: Path, offline_config) -> None:
    s = simulate_run(offline_config(0), snr=2.0, out=tmp_path / "run")

    # The decoder, calibrated on the simulated calibration block, works online.
    assert s["calibration"]["moves"] == 80 and s["calibration"]["cv_auc"] > 0.85
    assert s["online_auc"] > 0.85
    # The agent learned the demonstrated trajectory, and says so.
    assert s["irl_converged"] is True and s["ending"] == "converged"
    assert s["irl_iterations"] >= 1
    # Every move is decoded or counted as undecoded with its reason; truth matched by id.
    assert s["unaccounted_moves"] == []
    assert s["decoded_moves"] + s["undecoded_moves"] == s["moves"] == s["truth_moves"] > 0
    assert sum(s["undecoded_reasons"].values()) == s["undecoded_moves"]
    # The lead-in covers the decoder's filter warm-up: the first online move is decoded too.
    assert "warm-up" not in s["undecoded_reasons"]
    # A decision reaches the agent as soon as the sample that completes its window exists.
    assert s["latency_ms_min"] >= 0.0 and s["latency_ms_max"] <= 2 * 1000 / 512
    # Simulated time: the shape of time is real, the wall clock plays no part.
    assert s["timeline_seconds"] >= 1.5 * s["moves"]
    assert s["latency_wall_ms_p50"] is None and s["clock_speed"] is None
    assert s["speed_factor"] == pytest.approx(s["run_timeline_seconds"] / s["wall_seconds"])
    written = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert written["moves"] == s["moves"]
    events = [
        json.loads(line)
        for line in (tmp_path / "run" / "online_log.jsonl").read_text().splitlines()
    ]
    assert sum(e["event"] == "move" for e in events) == s["moves"]
    assert sum(e["event"] == "decision" for e in events) == s["moves"]
    # What the agent was told about its decoder, its estimate per iteration, the truth.
    told, est = s["irl_belief_told"], s["irl_belief_estimates"]
    assert told["n_error"] >= 10 and 0.5 < told["sensitivity"] <= 1
    # (free iterations, evaluated on what the memory knows, are the learner's own)
    assert len(est) >= s["irl_iterations"] and est[-1]["watched"] == s["irl_watched_moves"]
    assert 0.5 < s["online_sensitivity"] <= 1 and 0.5 < s["online_specificity"] <= 1


HOOK = """
[[trajectory]]
id = 1
name = "hook"
cells = [[0, 0], [1, 0], [1, 1], [1, 2], [1, 3], [1, 4], [1, 5], [1, 6], [1, 7], [1, 8],
         [1, 9], [0, 9]]
"""


def test_the_subject_intends_the_trajectory_of_the_file_it_is_given(
    tmp_path: Path, offline_config
) -> None:
    path = tmp_path / "hook.toml"
    path.write_text(HOOK, encoding="utf-8")
    config = offline_config(1, irl={"max_iterations": 1}, task={"trajectories_file": str(path)})
    s = simulate_run(config, snr=2.0, n_channels=16, out=tmp_path / "run")
    events = [
        json.loads(line)
        for line in (tmp_path / "run" / "calibration_log.jsonl").read_text().splitlines()
    ]
    scripted = sum(bool(e.get("scripted_error")) for e in events if e["event"] == "move")
    # The subject perceives exactly the script's wrong moves as errors (not every move off
    # the packaged trajectory 1).
    assert 0 < scripted == s["calibration"]["truth_errors"] < s["calibration"]["moves"] // 2


def test_same_seed_same_result_to_the_bit(offline_config) -> None:
    config = offline_config(3, irl={"max_iterations": 2})
    first = simulate_run(config, snr=1.0, n_channels=16)
    again = simulate_run(config, snr=1.0, n_channels=16)
    other = simulate_run(replace(config, seed=4), snr=1.0, n_channels=16)
    assert json.dumps(_without_wall(first)) == json.dumps(_without_wall(again))
    assert _without_wall(other) != _without_wall(first)


def test_sweep_aggregates_per_snr(tmp_path: Path, offline_config) -> None:
    config = offline_config(0, irl={"max_iterations": 1})
    s = run_sweep(config, snrs=[0.5, 2.0], runs=1, n_channels=16, out=tmp_path)
    assert [row["snr"] for row in s["by_snr"]] == [0.5, 2.0]
    assert all(row["runs"] == 1 for row in s["by_snr"])
    # Run i of every SNR shares its seed: same script, agent and background.
    assert [(r["snr"], r["run"]) for r in s["runs"]] == [(0.5, 0), (2.0, 0)]
    assert (tmp_path / "snr-2" / "run-000" / "summary.json").is_file()
    # The weaker subject's decoder is no better than the stronger one's.
    low, high = s["by_snr"]
    assert low["calibration_cv_auc_mean"] <= high["calibration_cv_auc_mean"]
    table = (tmp_path / "summary.md").read_text()
    assert table.count("\n") == 4 and "| 0.5 | 1 |" in table


def test_simulate_closed_loop_refuses_bad_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["simulate", "--task", "closed-loop", "--out", str(tmp_path), "--runs", "1"]
    for extra, message in (
        (["--snr", "-1"], "--snr must be >= 0"),
        (["--channels", "8"], "--channels must be between 16 and 64"),
        (["--calibration-moves", "-1"], "calibration_moves must be 0"),
        (["--permutations", "-1"], "--permutations must be 0 or more"),
        (["--trajectory", "99"], "trajectory"),
    ):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err


@pytest.mark.slow
def test_sweep_on_a_local_dask_cluster_matches_one_job(tmp_path: Path, offline_config) -> None:
    distributed = pytest.importorskip("distributed")
    config = offline_config(5, irl={"max_iterations": 1})
    kwargs = {"snrs": [1.0], "runs": 2, "n_channels": 16}
    alone = run_sweep(config, jobs=1, **kwargs)
    with (
        # Loopback only and no dashboard: the test listens on no fixed port of the machine
        # (a second suite running beside it took the dashboard's 8787).
        # One worker process: the runs still travel to another process and back (what the
        # backend adds); each further worker would only pay the imports again (~5 CPU-s).
        distributed.LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster),
    ):
        spread = run_sweep(config, jobs=2, backend="dask", out=tmp_path, **kwargs)

    def same(s: dict) -> list:
        runs = [(r["snr"], r["run"], r["moves"], r["online_auc"], r["ending"]) for r in s["runs"]]
        rows = [{k: v for k, v in r.items() if not k.startswith("speed")} for r in s["by_snr"]]
        return runs + rows

    assert same(spread) == same(alone)
    assert (tmp_path / "snr-1" / "run-001" / "summary.json").is_file()


def test_a_block_too_short_to_calibrate_is_a_counted_outcome(
    tmp_path: Path, offline_config
) -> None:
    config = offline_config(0, task={"calibration_moves": 20, "calibration_errors": 5})
    s = run_sweep(config, snrs=[2.0], runs=1, n_channels=16, out=tmp_path)
    (run,) = s["runs"]
    assert run["ending"] == "calibration-failed" and run["irl_converged"] is False
    row = s["by_snr"][0]
    assert row["calibration_failed"] == 1 and row["converged_share"] == 0.0
    assert row["watched_moves_mean"] is None
    detail = json.loads((tmp_path / "snr-2" / "run-000" / "summary.json").read_text())
    assert "error markers" in detail["calibration"]["error"]


def test_permutations_knob_keeps_the_decoders_default() -> None:
    from decoder.calibration import N_PERMUTATIONS

    settings = SessionConfig().decoder.calibration_settings()
    assert settings["n_permutations"] == N_PERMUTATIONS
    zero = override(SessionConfig(), decoder_permutations=0).decoder
    assert zero.calibration_settings()["n_permutations"] == 0
    with pytest.raises(UserError, match=r"decoder\.permutations must be >= 0"):
        override(SessionConfig(), decoder_permutations=-1)
