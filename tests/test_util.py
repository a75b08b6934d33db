"""visnav.util: atomic writes leave the old file or the new one, and versions names the libraries."""

import os
from pathlib import Path

import pytest

from visnav import util


def test_atomic_write_text_creates_parents_and_replaces(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "report.md"
    assert util.atomic_write_text(path, "first\n") == path
    util.atomic_write_text(path, "zweite Zeile – ü\n")
    assert path.read_text(encoding="utf-8") == "zweite Zeile – ü\n"
    assert os.listdir(path.parent) == ["report.md"]  # no temporary file left behind


def test_atomic_write_bytes_keeps_old_file_when_the_write_fails(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "weights.bin"
    util.atomic_write_bytes(path, b"old")

    def failing_replace(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(util.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        util.atomic_write_bytes(path, b"new")
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["weights.bin"]


def test_versions_reports_the_installed_libraries() -> None:
    import numpy
    import torch

    import visnav

    ver = util.versions()
    assert {"python", "platform", "visnav", "torch", "numpy", "gymnasium", "stable_baselines3",
            "git_commit"} <= set(ver)
    assert ver["torch"] == torch.__version__
    assert ver["numpy"] == numpy.__version__
    assert ver["visnav"] == visnav.__version__
