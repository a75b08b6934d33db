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


def test_atomic_temporaries_finds_what_a_killed_writer_left(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def killed(src: str, dst: str) -> None:
        raise KeyboardInterrupt  # the writer dies between the write and the rename

    monkeypatch.setattr(util.os, "replace", killed)
    real_unlink = Path.unlink
    monkeypatch.setattr(Path, "unlink", lambda self, missing_ok=False: None)  # ... and cannot clean up
    for name in ("step_000000100.json", "step_000000100.safetensors", "metrics.csv"):
        with pytest.raises(KeyboardInterrupt):
            util.atomic_write_bytes(tmp_path / name, b"x")
    monkeypatch.setattr(Path, "unlink", real_unlink)
    (tmp_path / ".step_notes.txt").write_text("not a temporary")
    left = util.atomic_temporaries(tmp_path, "step_*.json")
    assert [p.name.split(".")[1:3] for p in left] == [["step_000000100", "json"]]
    assert len(util.atomic_temporaries(tmp_path, "metrics.csv")) == 1
    assert util.atomic_temporaries(tmp_path, "config.yaml") == []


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
    assert "ray" in ver  # the rollout workers' Ray (None where it is not installed)
