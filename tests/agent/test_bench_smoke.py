"""The agent benchmarks still run: their ``main`` with tiny arguments."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_online_main(tmp_path, capsys):
    bench = load("bench_online")
    argv = ["--runs", "1", "--jobs", "1", "--trajectory", "1", "--out", str(tmp_path)]
    assert bench.main(argv) == 0
    out = capsys.readouterr().out
    assert "total wall time" in out and "bars:" in out and "| ErrP 70% |" in out
    data = json.loads((tmp_path / "bench_online.json").read_text())
    assert set(data["summaries"]) == {"1", "1 told 0.8", "1 detours"}


def test_bench_simulate_main(tmp_path, capsys):
    bench = load("bench_simulate")
    argv = ["--runs", "1", "--peer-runs", "1", "--jobs", "1", "--max-iterations", "5"]
    assert bench.main([*argv, "--out", str(tmp_path)]) == 0
    assert "ratio qlearning/value-iteration" in capsys.readouterr().out
    assert (tmp_path / "bench_summaries.json").stat().st_size > 100


@pytest.mark.slow
def test_bench_solver_scaling_main(tmp_path, capsys):
    bench = load("bench_solver_scaling")
    png, js = tmp_path / "s.png", tmp_path / "s.json"
    argv = ["--sizes", "4", "6", "--repeats", "1", "--mlp-sweeps", "2", "--png", str(png)]
    assert bench.main([*argv, "--json", str(js)]) == 0
    assert "slope of log(time)" in capsys.readouterr().out
    data = json.loads(js.read_text())
    assert data["states"] == [16, 36] and "value-iteration" in data["slopes"]
    assert png.stat().st_size > 1000


def test_bench_worlds_table_main(tmp_path, capsys):
    bench = load("bench_worlds_table")
    argv = ["--runs", "1", "--worlds", "report T1", "--methods", "non-linear", "--errp", "none",
            "--max-iterations", "30", "--out", str(tmp_path)]
    assert bench.main(argv) == 0
    assert "| report T1 | non-linear | none | 1 | 1/1 |" in capsys.readouterr().out
    assert (tmp_path / "table.md").read_text().count("\n") == 3


@pytest.mark.slow  # eight learner runs on weak decoders, ~20 s of CPU
def test_bench_weak_decoders_main(capsys):
    bench = load("bench_weak_decoders")
    assert bench.main(["--runs", "1", "--part", "scores"]) == 0
    out = capsys.readouterr().out
    assert "| 3 | 0.70 |" in out and "scores / decisions" in out


def test_plot_belief_main(tmp_path, capsys):
    run = tmp_path / "run-000"
    run.mkdir()
    summary = {
        "irl_belief_told": {"sensitivity": 0.7, "specificity": 0.8},
        "irl_belief_estimates": [
            {"iteration": 1, "watched": 10, "sensitivity": 0.75, "specificity": 0.78},
            {"iteration": 2, "watched": 14, "sensitivity": 0.77, "specificity": 0.77},
        ],
        "online_sensitivity": 0.8,
        "online_specificity": 0.76,
    }
    (run / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    out = tmp_path / "belief.png"
    assert load("plot_belief").main([str(run), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000 and "1 runs" in capsys.readouterr().out
