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
        # the recording is judged before the model: a wrong file is named first
        (["--mode", "replay", "--recording", "{bogus}", "--model", "{bogus}"], "not an XDF"),
        (["--mode", "calibration", "--headless", "--speed", "4"], "--clock-origin"),
        (["--mode", "calibration", "--headless", "--moves", "0"], "records nothing"),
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
    assert "argument --speed: a speed of 0 is out of range" in capsys.readouterr().err


def _non_session_xdf(path: Path) -> None:
    """An XDF as any LabRecorder user has: EEG and a stimulus marker stream, no session."""
    import numpy as np

    from app.recording.xdf_writer import XdfWriter, description_xml

    w = XdfWriter(path)
    w.add_stream(1, description_xml("amp", "EEG", ["Fz", "Cz", "Pz"], 100.0, "float32"))
    w.add_stream(2, description_xml("stim", "Markers", ["m"], 0.0, "string"))
    w.add_stream(3, description_xml("amp-moves", "Markers", ["m"], 0.0, "string"))
    w.write_numeric(1, np.zeros((200, 3), np.float32), 1000.0 + np.arange(200) / 100.0, "float32")
    w.write_strings(2, [["target"], ["1"]], [1000.5, 1001.0])
    w.write_strings(3, [["not a move"]], [1000.7])  # named like a moves stream, no move in it
    w.close()


def test_replay_of_a_non_session_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    xdf = tmp_path / "minimal.xdf"
    _non_session_xdf(xdf)
    model = tmp_path / "model.skops"
    model.write_text("not a model")  # never read: the file is refused first
    argv = ["session", "--mode", "replay", "--recording", str(xdf), "--model", str(model)]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "minimal.xdf holds no errp-irl move markers" in err
    assert "'stim' (Markers)" in err and "'amp-moves' (Markers)" in err
    assert "errp-irl replay FILE" in err


def test_replay_of_shared_non_session_xdf_is_refused(shared_data: Path) -> None:
    from app.recording.session_file import load_session_recording

    path = shared_data / "xdf-examples" / "minimal.xdf"
    if not path.is_file():
        pytest.skip(f"{path} not found")
    with pytest.raises(UserError, match="holds no errp-irl move markers"):
        load_session_recording(path)
