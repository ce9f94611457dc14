"""The session's TOML config: the shipped example, flags overriding it, one-line errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from app.config import SessionConfig, load_config, override
from app.errors import UserError

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "session.example.toml"


def test_example_config_documents_the_defaults() -> None:
    assert load_config(EXAMPLE) == SessionConfig()


def test_flags_override_the_file(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('mode = "calibration"\n[pacing]\nmove_interval = 2.0\n[streams]\neeg = "amp"\n')
    cfg = load_config(f)
    assert cfg.mode == "calibration" and cfg.pacing.move_interval == 2.0
    cfg = override(cfg, mode="online", pacing_move_interval=None, streams_eeg="cap", seed=4)
    assert cfg.mode == "online" and cfg.pacing.move_interval == 2.0
    assert cfg.streams.eeg == "cap" and cfg.seed == 4
    assert cfg.streams.moves() == "errp-irl-moves"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[pacing]\nmove_intervall = 2\n", "unknown key 'move_intervall'"),
        ("[pacing]\nmove_interval = 'fast'\n", "move_interval in [pacing]"),
        ("[nope]\nx = 1\n", "unknown key 'nope'"),
        ("mode = 'dream'\n", "mode 'dream' is not one of"),
        ("[pacing]\nmove_interval = 0\n", "move_interval and speed must be > 0"),
        ("mode = \n", "is not valid TOML"),
    ],
)
def test_bad_config_fails_with_one_line(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(UserError, match=re.escape(message)) as exc:
        load_config(f)
    assert "\n" not in str(exc.value)


def test_cli_reports_a_bad_config_without_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from app.cli import main

    f = tmp_path / "bad.toml"
    f.write_text("[task]\ntrajectory = 'one'\n")
    assert main(["session", "--config", str(f), "--headless"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("errp-irl session: error:") and "trajectory" in err
    assert len(err.splitlines()) == 1
