"""Atomic file writes (adtrack.files)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from adtrack.files import atomic_write, current_umask


def test_writes_text_and_bytes_with_ordinary_permissions(tmp_path: Path) -> None:
    target = tmp_path / "deep" / "summary.json"
    atomic_write(target, "{}\n")
    assert target.read_text(encoding="utf-8") == "{}\n"
    assert target.stat().st_mode & 0o777 == 0o666 & ~current_umask()
    atomic_write(target, b"\x00\x01", fsync=False)
    assert target.read_bytes() == b"\x00\x01"
    assert os.listdir(target.parent) == ["summary.json"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "result.txt"
    target.write_text("old")
    with pytest.raises(TypeError):
        atomic_write(target, 42)  # type: ignore[arg-type]
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["result.txt"]
