"""Smoke test of bench/bench_decoder.py: its main runs with tiny arguments."""

from __future__ import annotations

import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_decoder.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_decoder", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_decoder_smoke(capsys):
    _bench().main(["--smoke"])
    out = capsys.readouterr().out
    assert "one decision (xdawn4_ts" in out and "scipy sosfilt + CAR" in out
    assert "worst response folding into 0-25 Hz" in out


def test_null_study_smoke(shared_data, capsys):
    bench = _bench()
    from decoder.calibration import read_all

    files = sorted((shared_data / "eeg-notebooks-p300/subject2/session2").glob("*.csv"))
    res = bench.null_study(read_all(files[:2]), "smoke", n_rotations=3, n_shuffles=1,
                           families=["xdawn2_ts"], n_inner=2)  # fmt: skip
    assert res["new_rule_rotated"].endswith("/1") and res["old_rule_shuffled"].endswith("/1")
