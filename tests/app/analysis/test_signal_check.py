"""``errp-irl check``: a healthy synthetic stream passes; flat, railed, 10× noisy channels and a
stream in volts labelled µV fail, each named."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pylsl
import pytest

from app.analysis.signal_check import judge
from app.cli import main
from app.streams.info import stream_info
from app.synth.signal import EEGGenerator

SFREQ = 256.0


def _eeg(rng: np.random.Generator, seconds: float) -> tuple[np.ndarray, list[str]]:
    gen = EEGGenerator(rng, n_channels=16, sfreq=SFREQ)
    return gen.generate(int(seconds * SFREQ)), list(gen.ch_names)


def _faulty(data: np.ndarray) -> np.ndarray:
    out = data.copy()
    out[2] = 0.0  # flat: a disconnected input
    out[5] = np.clip(out[5] * 20, -60.0, 60.0)  # railed: the amplifier saturates
    out[9] = out[9] * 10.0  # noisy: ten times its neighbours
    return out


def _judge(data: np.ndarray, names: list[str], units: str = "microvolts"):
    times = np.arange(data.shape[1]) / SFREQ
    n = len(names)
    return judge("test", data, times, names, [units] * n, ["EEG"] * n, SFREQ)


def test_healthy_synthetic_eeg_passes(rng: np.random.Generator) -> None:
    data, names = _eeg(rng, 8.0)
    result = _judge(data, names)
    assert result.passed, result.problems
    assert set(result.quality.flags) == {"ok"}
    assert abs(result.rate_drift) < 1e-9
    table = result.table().splitlines()
    assert "PASS" in table[-1]
    # One precision per column and the line column's unit in its header.
    assert table[0].split()[:5] == ["channel", "RMS", "µV", "line", "%"]
    for row in table[1 : 1 + len(names)]:
        rms, line, z = row.split()[1:4]
        assert all(len(v.split(".")[1]) == 1 for v in (rms, line, z)), row


def test_flat_railed_and_noisy_channels_fail_by_name(rng: np.random.Generator) -> None:
    data, names = _eeg(rng, 8.0)
    result = _judge(_faulty(data), names)
    assert not result.passed
    flags = dict(zip(result.quality.ch_names, result.quality.flags, strict=True))
    assert flags[names[2]] == "flat"
    assert flags[names[5]] == "railed"
    assert flags[names[9]] == "noisy"
    assert sorted(result.quality.bad_channels) == sorted([names[2], names[5], names[9]])
    table = result.table()
    for i, flag in ((2, "flat"), (5, "railed"), (9, "noisy")):
        assert f"FAIL {flag}" in next(
            line for line in table.splitlines() if line.startswith(names[i])
        )


def test_volts_labelled_microvolts_fail_as_units(rng: np.random.Generator) -> None:
    data, names = _eeg(rng, 8.0)
    result = _judge(data * 1e-6, names)
    assert not result.passed
    assert result.units.startswith("implausible")
    assert any("volts labelled µV" in p for p in result.problems)
    # Declared as volts, the same numbers are fine.
    assert _judge(data * 1e-6, names, units="volts").passed


def test_rate_drift_fails_as_the_session_would_refuse(rng: np.random.Generator) -> None:
    data, names = _eeg(rng, 8.0)
    n = len(names)
    units, types = ["microvolts"] * n, ["EEG"] * n
    times = np.arange(data.shape[1]) / (SFREQ * 1.15)  # delivers 15 % more than promised
    result = judge("drifty", data, times, names, units, types, SFREQ)
    assert not result.passed
    assert any("delivers" in p and "but declares" in p for p in result.problems)
    # 5 % off: the session's rule warns and goes on, so the check does not fail on it.
    times = np.arange(data.shape[1]) / (SFREQ * 1.05)
    assert judge("slightly", data, times, names, units, types, SFREQ).passed


class _Outlet:
    """A real LSL EEG stream of generated data, pushed in real time from a thread."""

    def __init__(
        self, name: str, data: np.ndarray, names: list[str], units: str, stype: str = "EEG"
    ) -> None:
        info = stream_info(name, stype, names, SFREQ, f"{name}-src", units=units)
        self.outlet = pylsl.StreamOutlet(info, chunk_size=8)
        self.data = data
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        t0 = pylsl.local_clock()
        k = 0
        step = int(SFREQ / 50)
        while not self._stop.is_set() and k + step <= self.data.shape[1]:
            due = t0 + (k + step) / SFREQ
            time.sleep(max(0.0, due - pylsl.local_clock()))
            stamps = t0 + np.arange(k, k + step) / SFREQ
            self.outlet.push_chunk(self.data[:, k : k + step].T.astype(np.float32), stamps)
            k += step

    def __enter__(self) -> _Outlet:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self.thread.join(5)


@pytest.mark.lsl
@pytest.mark.slow  # three real-time checks of 2 s each
def test_check_command_over_lsl(
    rng: np.random.Generator, capsys: pytest.CaptureFixture[str], source_id: str
) -> None:
    data, names = _eeg(rng, 20.0)
    healthy, faulty, volts = (f"{source_id}-{kind}" for kind in ("healthy", "faulty", "volts"))
    with _Outlet(healthy, data, names, "microvolts"):
        assert main(["check", "--eeg-stream", healthy, "--seconds", "2"]) == 0
    out = capsys.readouterr().out
    assert f"{healthy}: PASS" in out
    with _Outlet(faulty, _faulty(data), names, "microvolts"):
        code = main(["check", "--eeg-stream", faulty, "--seconds", "2", "--json"])
    assert code == 1
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # stdout is one JSON document
    assert doc["passed"] is False
    assert sorted(doc["bad_channels"]) == sorted([names[2], names[5], names[9]])
    assert "FAIL flat" in captured.err  # the table went to stderr
    with _Outlet(volts, data * 1e-6, names, "microvolts"):
        assert main(["check", "--eeg-stream", volts, "--seconds", "2"]) == 1
    assert "volts labelled µV" in capsys.readouterr().out


@pytest.mark.lsl
def test_session_refuses_to_calibrate_on_a_failing_montage(
    tmp_path, rng: np.random.Generator, source_id: str
) -> None:
    from dataclasses import replace

    from app.config import SessionConfig
    from app.errors import UserError
    from app.session.live import run_session
    from app.session.ports import SessionOutlets
    from app.streams.clock import StreamClock

    data, names = _eeg(rng, 30.0)
    prefix = source_id.replace("_", "-")
    config = SessionConfig(record=False)
    config = replace(
        config,
        streams=replace(config.streams, prefix=prefix, eeg=f"{prefix}-amp"),
        check=replace(config.check, seconds=3.0),
    )
    with (
        _Outlet(config.streams.eeg, _faulty(data), names, "microvolts"),
        pytest.raises(UserError, match=f"montage check failed.*{names[2]} .flat") as excinfo,
    ):
        run_session(
            config,
            mode="calibration",
            out=tmp_path / "cal",
            clock=StreamClock(),
            outlets=SessionOutlets.from_config(config.streams),
            rng=np.random.default_rng(0),
        )
    # The one line names every bad channel; a start that failed leaves no session folder
    # behind (issue 11), so the next attempt can use the same --out.
    assert names[9] in str(excinfo.value)
    assert not (tmp_path / "cal").exists()


@pytest.mark.lsl
@pytest.mark.slow  # a real-time check plus a resolve time-out, ~5 s
def test_lower_case_eeg_type_is_found_by_check_and_session(
    rng: np.random.Generator, capsys: pytest.CaptureFixture[str], source_id: str
) -> None:
    """MNE-LSL's player announces type ``eeg``: ``check`` and the session's receiver take it;
    a type it does not have is still refused in one line."""
    from dataclasses import replace

    from app.config import SessionConfig
    from app.session.live import open_receiver
    from app.streams.clock import StreamClock

    name = f"{source_id}-player"
    data, names = _eeg(rng, 20.0)
    with _Outlet(name, data, names, "microvolts", stype="eeg"):
        assert main(["check", "--eeg-stream", name, "--seconds", "2", "--timeout", "5"]) == 0
        assert f"{name}: PASS" in capsys.readouterr().out
        code = main(["check", "--eeg-stream", name, "--eeg-type", "ErrP", "--timeout", "1"])
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "type='ErrP' (any case)" in err, err
        config = SessionConfig(record=False)
        config = replace(config, streams=replace(config.streams, eeg=name, resolve_timeout=5.0))
        source = open_receiver(config, StreamClock())
        try:
            assert source.receiver.info.type == "eeg"
            assert source.receiver.info.name == name
            assert source.wait(5.0)
        finally:
            source.receiver.disconnect()
