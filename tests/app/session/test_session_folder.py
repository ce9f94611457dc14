"""Session folders: refused when they hold an earlier session, created late, removed on a
failed start."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.errors import UserError
from app.session.folder import SessionFolder, expand


def test_a_folder_with_an_earlier_session_is_refused(tmp_path: Path) -> None:
    old = tmp_path / "s"
    old.mkdir()
    (old / "recording.xdf").write_bytes(b"XDF: participant 1")
    with pytest.raises(UserError, match=r"already holds files.*--overwrite"):
        SessionFolder(old)
    assert (old / "recording.xdf").read_bytes() == b"XDF: participant 1"


def test_overwrite_empties_the_folder_only_when_the_session_starts(tmp_path: Path) -> None:
    old = tmp_path / "s"
    old.mkdir()
    (old / "model.skops").write_text("old")
    folder = SessionFolder(old, overwrite=True)
    assert (old / "model.skops").exists()  # nothing touched before create()
    folder.create()
    assert list(old.iterdir()) == []


def test_nothing_is_written_before_create_and_a_failed_start_leaves_nothing(tmp_path):
    folder = SessionFolder(tmp_path / "runs" / "s")
    assert not folder.path.exists()
    folder.create()
    (folder.path / "config.json").write_text("{}")
    folder.abandon()
    assert not folder.path.exists()


def test_an_empty_existing_folder_is_fine_and_stays(tmp_path: Path) -> None:
    folder = SessionFolder(tmp_path)
    folder.create()
    (tmp_path / "agent_log.jsonl").write_text("")
    folder.abandon()
    assert tmp_path.is_dir() and list(tmp_path.iterdir()) == []


def test_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(UserError, match="is a file"):
        SessionFolder(tmp_path / "f")


def test_time_makes_a_fresh_folder() -> None:
    assert expand("runs/session-{time}", 0.0).name.startswith("session-19")
    assert expand("runs/s") == Path("runs/s")
