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
        ("[pacing]\nmove_interval = 0\n", "pacing.move_interval must be at least 0.1 s"),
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


def _float_keys() -> list[str]:
    from dataclasses import fields

    config = SessionConfig()
    keys = []
    for f in fields(config):
        section = getattr(config, f.name)
        if hasattr(section, "__dataclass_fields__"):
            floats = [
                g.name for g in fields(section) if isinstance(getattr(section, g.name), float)
            ]
            keys += [f"{f.name}.{name}" for name in floats]
    return keys


@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
@pytest.mark.parametrize("key", _float_keys())
def test_every_float_must_be_finite(tmp_path: Path, key: str, value: str) -> None:
    section, name = key.split(".")
    f = tmp_path / "s.toml"
    f.write_text(f"[{section}]\n{name} = {value}\n")
    with pytest.raises(UserError, match=rf"^{re.escape(key)} must be a finite number"):
        load_config(f)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        ({"streams_resolve_timeout": 0.0}, "resolve_timeout must be > 0"),
        ({"seed": -1}, "seed must be >= 0"),
        ({"irl_gamma": 5.0}, r"gamma must be in \(0, 1\)"),
        ({"irl_gamma": 1.0}, r"gamma must be in \(0, 1\)"),
        ({"irl_epsilon": -1.0}, "epsilon must be > 0"),
        ({"irl_algorithm": "foo"}, "algorithm 'foo' is not one of projection, max-margin"),
        ({"irl_prior": 1.5}, r"prior must be in \(0, 1\)"),
        ({"pacing_lead_in": -1.0}, "lead_in must be >= 0"),
        ({"pacing_clock_origin": -3.0}, "clock_origin must be an LSL time"),
        ({"task_trajectory": 0}, "trajectory must be >= 1"),
        ({"streams_prefix": " "}, "prefix must not be empty"),
        ({"lsl_scope": "planet"}, "LSL scope 'planet' is not one of machine"),
        ({"lsl_session_id": "rig 3;rm"}, "LSL session id"),
    ],
)
def test_values_out_of_range_are_refused_before_anything_starts(flags, message) -> None:
    with pytest.raises(UserError, match=message):
        override(SessionConfig(), **flags)


def test_out_naming_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    with pytest.raises(UserError, match="is a file, not a folder"):
        override(SessionConfig(), out=str(tmp_path / "afile"))
