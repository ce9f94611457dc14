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


ONLINE_KEYS = {
    "succeeded",
    "follows_intended",
    "watched_moves_mean",
    "watched_moves_p90",
    "watched_moves_success_mean",
    "stalled",
    "budget_exhausted",
    "belief",
    "top_weights_l1",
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
    assert s["errp_feature"] == "evidence" and c["converged"] == 2 and c["succeeded"] == 2
    assert s["conditions"][1]["errp"] == "0.7/0.9" and s["conditions"][1]["specificity"] == 0.9
    assert set(c) >= ONLINE_KEYS and c["belief"] == "0.9" and s["belief"] == "true condition"
    assert c["stalled"] == c["budget_exhausted"] == 0 and c["watched_moves_p90"] > 0
    assert s["conditions"][1]["belief"] == "0.7/0.9"


def test_simulate_online_belief_corruption_and_vote_baseline(tmp_path):
    out = tmp_path / "misjudged"
    argv = ["simulate", "--task", "online", "--errp", "0.7", "--errp-belief", "0.8"]
    argv += ["--demo-corruption", "0.2", "--runs", "2", "--jobs", "1", "--no-progress"]
    assert main([*argv, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    c = s["conditions"][0]
    assert s["belief"] == "0.8" and s["demo_corruption"] == 0.2 and c["belief"] == "0.8"
    assert c["succeeded"] == c["follows_intended"] == 2 and c["reproduces_demo"] == 0
    assert "detours" in (out / "summary.md").read_text()
    runs = json.loads((out / "runs.json").read_text())["0.7"]
    assert {r["stop_reason"] for r in runs} == {"converged"}
    # The plain loop of main (vote memory, 30-move rollouts) stays available as a baseline.
    base = tmp_path / "vote"
    argv = ["simulate", "--task", "online", "--errp", "1.0", "--errp-feature", "vote"]
    argv += ["--max-rollout-moves", "30", "--runs", "2", "--jobs", "1", "--no-progress"]
    assert main([*argv, "--out", str(base)]) == 0
    v = json.loads((base / "summary.json").read_text())
    assert v["errp_feature"] == "vote" and v["conditions"][0]["converged"] == 2


def test_simulate_intended_file_and_named_trajectory(tmp_path):
    # The demonstration (packaged trajectory 1) detours; the person intends the straight line.
    demo = tmp_path / "demo.toml"
    cells = "[[0, 0], [1, 0], [1, 1], [0, 1], [0, 2], [0, 3], [0, 4], [0, 5], [0, 6], [0, 7], "
    demo.write_text(f"[[trajectory]]\nid = 1\ncells = {cells}[0, 8], [0, 9]]\n")
    argv = ["simulate", "--task", "online", "--errp", "0.9", "--runs", "2", "--jobs", "1"]
    argv += ["--trajectories", str(demo), "--intended", "agent/data/trajectories.toml"]
    out = tmp_path / "intended"
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    c = json.loads((out / "summary.json").read_text())["conditions"][0]
    assert c["follows_intended"] == 2 and c["reproduces_demo"] == 0
    out3x = tmp_path / "3x"
    argv = ["simulate", "--task", "online", "--trajectory", "3x", "--errp", "1.0", "--runs", "1"]
    assert main([*argv, "--jobs", "1", "--out", str(out3x), "--no-progress"]) == 0
    s = json.loads((out3x / "summary.json").read_text())
    assert s["trajectory"] == "3x" and s["conditions"][0]["succeeded"] == 1
    assert s["conditions"][0]["reproduces_demo"] == 0  # no stationary policy can


def test_qlearning_patience_and_l1_weights(tmp_path):
    out = tmp_path / "ql"
    argv = ["simulate", "--errp", "1.0", "--runs", "2", "--qlearning-patience", "50"]
    assert main([*argv, "--jobs", "1", "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    c = s["conditions"][0]
    assert s["qlearning_patience"] == 50 and c["top_weights_l1"][0][0] == "ErrP"
    assert abs(c["top_weights_l1"][0][1]) < abs(c["top_weights"][0][1])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--errp", "loud"], "--errp 'loud' is not understood"),
        (["--trajectory", "7"], "trajectory 7 is not defined"),
        (["--errp", "0.9", "--errp", "0.90"], "repeat"),
        (["--runs", "0"], "--runs 0"),
        (["--backend", "foo"], "not a joblib backend"),
        (["--task", "online", "--errp-belief", "loud"], "--errp-belief 'loud'"),
        (["--task", "online", "--errp-belief", "0.5"], "no evidence"),
        (["--errp-belief", "0.8"], "--errp-belief does not apply to --task irl"),
        (["--task", "online", "--demo-corruption", "1.5"], "--demo-corruption 1.5"),
        (["--task", "online", "--watched-budget", "0"], "--watched-budget must be at least 1"),
        (["--qlearning-patience", "0"], "--qlearning-patience 0"),
        (["--errp-feature", "evidence"], "use it with --task online"),
        (["--task", "online", "--intended", "nope.toml"], "not found"),
        (["--algorithm", "deep-maxent", "--solver", "lspi"], "drop --solver"),
    ],
)
def test_bad_input_one_line(tmp_path, capsys, extra, message):
    assert main(["simulate", *extra, "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_bad_trajectory_file(tmp_path, capsys):
    f = tmp_path / "t.toml"
    f.write_text("[[trajectory]]\nid = 1\ncells = [[0, 0], [0, 1], [5, 1]]\n")
    assert main(["simulate", "--trajectories", str(f), "--out", str(tmp_path / "out")]) == 2
    assert "skips cells" in capsys.readouterr().err


def test_closed_loop_recorded_subject_flags_are_one_line_errors(tmp_path, capsys):
    base = ["simulate", "--task", "closed-loop", "--out", str(tmp_path / "r")]
    assert main([*base, "--subject-recordings", str(tmp_path / "none.fif"),
                 "--error-marker", "2", "--correct-marker", "1"]) == 2  # fmt: skip
    assert "recording not found" in capsys.readouterr().err
    assert main([*base, "--subject-recordings", str(tmp_path / "none.fif")]) == 2
    assert "needs --error-marker M and --correct-marker M" in capsys.readouterr().err
    assert main([*base, "--error-marker", "2"]) == 2
    assert "go with --subject-recordings" in capsys.readouterr().err


@pytest.mark.slow  # a calibration block and an online session on real epochs
def test_closed_loop_on_a_recorded_epochs_file(tmp_path, capsys):
    import mne
    import numpy as np

    from app.synth.signal import simulate_calibration_raw

    raw = simulate_calibration_raw(300.0, np.random.default_rng(8), n_channels=16, sfreq=256.0,
                                   snr=2.0)  # fmt: skip
    events, ids = mne.events_from_annotations(raw, {"error": 1, "correct": 2}, verbose="error")
    epochs = mne.Epochs(raw, events, ids, tmin=-0.2, tmax=0.9, baseline=None, preload=True,
                        verbose="error")  # fmt: skip
    epochs.save(tmp_path / "s-epo.fif", verbose="error")
    rc = main(["simulate", "--task", "closed-loop", "--out", str(tmp_path / "r"),
               "--subject-recordings", str(tmp_path / "s-epo.fif"), "--error-marker", "error",
               "--correct-marker", "correct", "--calibration-moves", "120",
               "--runs", "1"])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0, out
    run = json.loads((tmp_path / "r" / "summary.json").read_text())["runs"][0]
    assert run["online_auc"] > 0.75 and "recorded_subject" in run
    assert "watched moves" in out


#: A value for every flag of ``errp-irl simulate`` that differs from its default.
SAMPLE_FLAGS = {
    "trajectory": ["--trajectory", "2"],
    "trajectories": ["--trajectories", "mine.toml"],
    "errp": ["--errp", "0.9"],
    "runs": ["--runs", "3"],
    "seed": ["--seed", "5"],
    "algorithm": ["--algorithm", "max-margin"],
    "world": ["--world", "reach"],
    "features": ["--features", "rbf"],
    "solver": ["--solver", "value-iteration"],
    "errp_feature": ["--errp-feature", "vote"],
    "errp_belief": ["--errp-belief", "0.9"],
    "demo_corruption": ["--demo-corruption", "0.1"],
    "intended": ["--intended", "intended.toml"],
    "watched_budget": ["--watched-budget", "100"],
    "rate_probes": ["--rate-probes"],
    "qlearning_patience": ["--qlearning-patience", "7"],
    "gamma": ["--gamma", "0.8"],
    "epsilon": ["--epsilon", "0.01"],
    "max_iterations": ["--max-iterations", "7"],
    "max_rollout_moves": ["--max-rollout-moves", "9"],
    "jobs": ["--jobs", "2"],
    "backend": ["--backend", "threading"],
    "out": ["--out", "elsewhere"],
    "overwrite": ["--overwrite"],
    "no_progress": ["--no-progress"],
    "snr": ["--snr", "1.5"],
    "channels": ["--channels", "16"],
    "calibration_moves": ["--calibration-moves", "40"],
    "calibration_errors": ["--calibration-errors", "10"],
    "evidence": ["--evidence", "decisions"],
    "coadapt": ["--coadapt"],
    "permutations": ["--permutations", "0"],
    "subject_recordings": ["--subject-recordings", "a.csv"],
    "error_marker": ["--error-marker", "2"],
    "correct_marker": ["--correct-marker", "1"],
}

#: Flags the runner reads itself (workers, backend, output folder, progress bar), not a config.
RUNNER_FLAGS = {"jobs", "backend", "out", "overwrite", "no_progress"}
#: The recorded subject's flags choose the subject, not the sweep's config.
RUNNER_FLAGS |= {"subject_recordings", "error_marker", "correct_marker"}


def _simulate_args(argv: list[str]):
    from app.cli import build_parser

    return build_parser().parse_args(["simulate", *argv])


def test_every_simulate_flag_is_declared_with_the_tasks_that_read_it():
    from app.commands.simulate import FLAG_TASKS

    args = vars(_simulate_args([]))
    own = set(args) - {"task", "command", "_run", "verbose", "quiet", "json"}
    own -= {"lsl_scope", "lsl_session_id"}  # the top-level parser's, every command has them
    assert own == set(FLAG_TASKS) == set(SAMPLE_FLAGS)


def _built(task: str, argv: list[str]):
    from app.commands.simulate import experiment_config, refuse_foreign_flags
    from app.commands.simulate_closed_loop import sweep

    args = _simulate_args(["--task", task, *argv])
    refuse_foreign_flags(args)
    return sweep(args) if task == "closed-loop" else experiment_config(args)


@pytest.mark.parametrize("task", ["irl", "rl", "online", "closed-loop"])
def test_every_flag_of_every_task_is_honoured_or_refused(task, tmp_path, capsys):
    from app.commands.simulate import FLAG_TASKS

    base = _built(task, [])
    for dest, argv in SAMPLE_FLAGS.items():
        if task not in FLAG_TASKS[dest]:
            code = main(["simulate", "--task", task, *argv, "--out", str(tmp_path / "x")])
            err = capsys.readouterr().err.strip()
            assert code == 2, dest
            assert f"does not apply to --task {task}" in err and "\n" not in err, dest
            assert not (tmp_path / "x").exists()
        elif dest not in RUNNER_FLAGS:
            assert _built(task, argv) != base, f"--task {task} ignores {argv[0]}"


def test_simulate_refuses_a_folder_that_holds_results(tmp_path, capsys):
    out = tmp_path / "sim"
    (out / "snr-1").mkdir(parents=True)
    (out / "summary.json").write_text("{}\n")
    argv = ["simulate", "--runs", "1", "--jobs", "1", "--max-iterations", "2", "--no-progress"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "already holds files" in err and "--overwrite" in err
    assert (out / "summary.json").read_text() == "{}\n"
    assert main([*argv, "--out", str(out), "--overwrite"]) == 0
    assert not (out / "snr-1").exists()  # nothing stale left mixed in
    assert (out / "summary.json").read_text() != "{}\n"
