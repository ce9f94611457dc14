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
    assert "| report T1 | non-linear | none | 1/1 |" in capsys.readouterr().out
    assert (tmp_path / "table.md").read_text().count("\n") == 3
