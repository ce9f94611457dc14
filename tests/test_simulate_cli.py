"""``errp-irl simulate`` end to end: files written, layout, one-line errors."""

from __future__ import annotations

import json

import pytest

from app.cli import main

KEYS = {
    "errp",
    "runs",
    "converged",
    "iterations_mean",
    "iterations_std",
    "timesteps_mean",
    "timesteps_std",
    "reproduces_demo",
    "top_weights",
}


def test_simulate_irl_smoke(tmp_path, capsys):
    out = tmp_path / "t1"
    argv = ["simulate", "--trajectory", "1", "--errp", "none", "--errp", "1.0", "--runs", "3"]
    argv += ["--jobs", "1", "--solver", "value-iteration", "--max-iterations", "200"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trajectory"] == 1 and set(summary["ttest"]) >= {"iterations_p", "timesteps_p"}
    none, errp = summary["conditions"]
    assert set(none) >= KEYS and none["errp"] == "none" and errp["errp"] == 1.0
    assert errp["runs"] == 3 and errp["converged"] == 3 and errp["reproduces_demo"] == 3
    assert len(errp["top_weights"]) == 5 and "ErrP" in [n for n, _ in errp["top_weights"][:3]]
    assert (out / "convergence.png").stat().st_size > 10_000
    assert (out / "summary.md").read_text().startswith("**Trajectory 1")
    assert "| ErrP 100% |" in capsys.readouterr().out
    runs = json.loads((out / "runs.json").read_text())
    assert len(runs["none"]) == 3 and runs["1"][0]["t_history"][-1] <= 0.05


def test_simulate_rl_and_online(tmp_path):
    rl = tmp_path / "rl"
    argv = ["simulate", "--task", "rl", "--errp", "none", "--errp", "1.0", "--runs", "2"]
    assert main([*argv, "--jobs", "1", "--out", str(rl), "--no-progress"]) == 0
    s = json.loads((rl / "summary.json").read_text())
    assert s["task"] == "rl" and s["conditions"][1]["converged"] == 2
    on = tmp_path / "online"
    argv = ["simulate", "--task", "online", "--errp", "0.9", "--errp", "0.7/0.9", "--runs", "2"]
    assert main([*argv, "--jobs", "2", "--out", str(on), "--no-progress"]) == 0
    s = json.loads((on / "summary.json").read_text())
    c = s["conditions"][0]
    assert s["errp_feature"] == "vote" and c["converged"] == 2
    assert s["conditions"][1]["errp"] == "0.7/0.9" and s["conditions"][1]["specificity"] == 0.9


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--errp", "loud"], "--errp 'loud' is not understood"),
        (["--trajectory", "7"], "trajectory 7 is not defined"),
        (["--errp", "0.9", "--errp", "0.90"], "repeat"),
        (["--runs", "0"], "--runs 0"),
        (["--backend", "foo"], "not a joblib backend"),
    ],
)
def test_bad_input_one_line(tmp_path, capsys, extra, message):
    assert main(["simulate", *extra, "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_bad_trajectory_file(tmp_path, capsys):
    f = tmp_path / "t.toml"
    f.write_text("[[trajectory]]\nid = 1\ncells = [[0, 0], [0, 1], [5, 1]]\n")
    assert main(["simulate", "--trajectories", str(f), "--out", str(tmp_path)]) == 2
    assert "skips cells" in capsys.readouterr().err
