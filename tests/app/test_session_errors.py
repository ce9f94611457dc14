"""Bad input to a session ends with one line saying what is wrong and how to fix it."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli import main
from app.errors import UserError
from app.session.decoding import channel_index


def test_stream_missing_model_channels_is_refused() -> None:
    with pytest.raises(UserError, match="lacks channels FCz") as exc:
        channel_index(["Fz", "FCz", "Cz"], ["Fz", "Cz", "Pz"], "amp")
    assert "recalibrate" in str(exc.value)
    # Extra channels (a sample counter, EOG) are fine; rows follow the model's order.
    assert channel_index(["Cz", "Fz"], ["Fz", "Cz", "sample_index"], "amp").tolist() == [1, 0]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--mode", "online", "--headless"], "needs a decoder model"),
        (["--mode", "online", "--headless", "--model", "{bogus}"], "not an errp-irl model"),
        (["--mode", "replay", "--model", "{bogus}"], "needs --recording"),
        (["--mode", "replay", "--recording", "{bogus}", "--model", "{bogus}"], "not an errp-irl"),
        (["--mode", "calibration", "--headless", "--speed", "4"], "--clock-origin"),
    ],
)
def test_session_command_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    bogus = tmp_path / "model.skops"
    bogus.write_text("not a model")
    argv = [a.replace("{bogus}", str(bogus)) for a in argv]
    assert main(["session", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_demo_refuses_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--headless", "--channels", "8"]) == 2
    assert "--channels must be between 16 and 64" in capsys.readouterr().err
    assert main(["demo", "--headless", "--speed", "0"]) == 2
    assert "--speed must be > 0" in capsys.readouterr().err
