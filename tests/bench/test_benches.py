"""Every app bench runs: its ``main`` with tiny arguments (benches report, tests do not time)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"


def _main(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}_smoke", BENCH / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_bench_synth_runs(capsys: pytest.CaptureFixture[str]) -> None:
    _main("bench_synth")(["--seconds", "0.3", "--signal-seconds", "1"])
    out = capsys.readouterr().out
    assert "64 ch / 32 ch cost ratio" in out and "SyntheticSubject on LSL" in out


@pytest.mark.lsl
@pytest.mark.slow  # three real-time variants, ~5 s
def test_bench_acquisition_runs(capsys: pytest.CaptureFixture[str]) -> None:
    _main("bench_acquisition")(["--seconds", "1", "--channels", "4", "--srate", "512"])
    out = capsys.readouterr().out
    assert "receiver / bare pylsl" in out
    assert out.count("True") == 3  # every variant received contiguous samples


@pytest.mark.lsl
@pytest.mark.slow
def test_bench_session_runs(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--moves", "4", "--channels", "16", "--speed", "8", "--calibration-seconds", "150"]
    argv += ["--permutations", "0"]  # the significance test is no part of what it measures
    _main("bench_session")([*argv, "--no-gui"])
    out = capsys.readouterr().out
    assert "live, GUI off" in out and "offline (simulated clock)" in out
    assert "offline / live" in out
