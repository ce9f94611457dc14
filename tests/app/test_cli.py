"""The command line itself: help and argument errors."""

from __future__ import annotations

import pytest

from app.cli import main


def test_help_lists_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    assert "errp-irl" in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("errp-irl ")


def test_json_is_the_only_stdout_and_quiet_is_quiet(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    argv = ["simulate", "--trajectory", "1", "--errp", "0.8", "--runs", "2", "--seed", "0"]
    argv += ["--max-iterations", "5"]  # what is printed where does not depend on convergence
    # --jobs 1: the runs print (or not) in this process, where capsys sees it; no worker start
    argv += ["--jobs", "1", "--no-progress", "--out", str(tmp_path / "sim")]
    assert main([*argv, "--json", "-q"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # one JSON document, nothing else
    assert doc["trajectory"] == 1
    assert "runs in" in captured.err  # the prose went to stderr


def test_participant_screen_that_does_not_exist_is_one_line() -> None:
    pytest.importorskip("PySide6")
    import pylsl

    from app.errors import UserError
    from app.gui.participant import ParticipantWindow, choose_graphics
    from app.gui.window import ensure_app
    from app.session.state import GridGeometry

    choose_graphics("auto")
    ensure_app()
    win = ParticipantWindow(GridGeometry(), pylsl.local_clock)
    with pytest.raises(UserError, match="--participant-screen 7 does not exist"):
        win.show_on(7, fullscreen=True)
    win.close_for_good()
