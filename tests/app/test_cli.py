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


#: Runs the command line in a fresh interpreter on each argv (one JSON list a line) and says,
#: after each, its exit status, its stderr and which heavy libraries were imported by then.
_PROBE = """
import contextlib, io, json, sys
from app.cli import main

for line in sys.stdin:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(json.loads(line))
    heavy = [m for m in ("mne", "mne_bids", "sklearn", "pyriemann", "matplotlib", "PySide6")
             if m in sys.modules]
    print(json.dumps({"code": code, "err": err.getvalue(), "heavy": heavy}), flush=True)
"""

#: Bad flags of every command, each refused before the command loads MNE, scikit-learn, the
#: session or Qt (``demo --speed 1e308`` was refused only after ~3 s of those imports).
BAD_FLAGS = [
    ["demo", "--headless", "--speed", "1e308"],
    ["demo", "--headless", "--speed", "fast"],
    ["demo", "--headless", "--channels", "8"],
    ["session", "--headless", "--speed", "1e308"],
    ["session", "--headless", "--interval", "1e-6"],
    ["replay", "x.xdf", "--speed", "1e-300"],
    ["synth", "--clock-speed", "1e308"],
    ["synth", "--duration", "-1"],
    ["synth", "--srate", "1e7"],
    ["record", "o.xdf", "--wait", "-1"],
    ["check", "--eeg-stream", "x", "--seconds", "1e308"],
    ["check-display", "--screen-sensor", "--no-such-flag"],
    ["export-bids", "x.xdf", "--line-freq", "0", "--bids-root", "b", "--subject", "01"],
    ["export-bids", "x.xdf", "--run", "-1", "--bids-root", "b", "--subject", "01"],
    ["evaluate", "m.skops", "x.xdf", "--adapt", "0", "--out", "e.json"],
    ["calibrate", "x.xdf", "--error-marker", "2", "--correct-marker", "1", "--out", "m.skops",
     "--permutations", "-1"],
    ["calibrate", "x.xdf", "--error-marker", "2", "--correct-marker", "1", "--out", "m.skops",
     "--h-freq", "-5"],
    ["calibrate", "x.xdf", "--error-marker", "2", "--correct-marker", "1", "--out", "m.skops",
     "--notch", "0"],
    ["simulate", "--runs", "0"],
    ["simulate", "--task", "closed-loop", "--snr", "-1", "--out", "sim"],
]


def test_a_bad_flag_is_refused_in_one_line_before_the_heavy_imports(tmp_path) -> None:
    import json
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", _PROBE],
        input="".join(json.dumps(argv) + "\n" for argv in BAD_FLAGS),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(results) == len(BAD_FLAGS)
    for argv, r in zip(BAD_FLAGS, results, strict=True):
        lines = r["err"].strip().splitlines()
        assert r["code"] == 2 and len(lines) == 1, (argv, r["err"])
        assert lines[0].startswith(f"errp-irl {argv[0]}: error: "), (argv, lines[0])
        # the probe runs every argv in one process: the first to import one is to blame
        assert r["heavy"] == [], (argv, r["heavy"])
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written
