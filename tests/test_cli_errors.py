"""Hostile command-line input: numbers out of range are refused while parsing; an OS error on a path the user
named (a file in the way, a place that cannot be written, a full disk) is one line and exit code 2.

Tests run as root here, so ``chmod`` does not make a folder unwritable: an unwritable place is a path below an
existing *file* (the OS answers NotADirectoryError / FileExistsError) or below ``/proc`` (no files can be made).
"""

from __future__ import annotations

import errno
import os
import types
from pathlib import Path

import pytest

from visnav import util
from visnav.cli import build_parser, main
from visnav.commands import CLIError, writing_to

CARTPOLE = ["--algo", "improved-reinforce", "--env", "CartPole-v1", "--num-envs", "4", "--eval-every", "0",
            "--no-progress", "--set", "eval_episodes=2", "--set", "torch_threads=1"]


def _one_line_exit_2(argv, capsys) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith("error:"), captured.err
    assert "Traceback" not in captured.err
    return captured.err


@pytest.fixture
def blocking_file(tmp_path) -> Path:
    """A plain file: any path below it cannot be made."""
    path = tmp_path / "a_file"
    path.write_text("not a folder\n")
    return path


# --- numbers -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["-1", "0"])
def test_evaluate_episodes_below_one_is_an_error(value, monkeypatch, capsys):
    # -1 used to evaluate 199 of 200 instances (a slice), 0 to print every metric as null and exit 0
    import visnav.eval.runner as runner

    def must_not_run(*args, **kwargs):
        raise AssertionError("the evaluation started")

    monkeypatch.setattr(runner, "evaluate", must_not_run)
    err = _one_line_exit_2(["evaluate", "--planner", "--suite", "sim", "--episodes", value], capsys)
    assert f"argument --episodes: expected an integer >= 1, got {value}" in err


@pytest.mark.parametrize(("argv", "flag"), [
    (["evaluate", "--planner", "--suite", "sim", "--seed", "-1"], "--seed"),
    (["evaluate", "--planner", "--suite", "sim", "--threads", "0"], "--threads"),
    (["train", "--algo", "reinforce", "--out", "r", "--steps", "0"], "--steps"),
    (["train", "--algo", "reinforce", "--out", "r", "--steps", "-5"], "--steps"),
    (["train", "--algo", "reinforce", "--out", "r", "--seed", "-1"], "--seed"),
    (["train", "--algo", "reinforce", "--out", "r", "--num-envs", "0"], "--num-envs"),
    (["train", "--algo", "reinforce", "--out", "r", "--eval-every", "-1"], "--eval-every"),
    (["bench", "env", "--steps", "0"], "--steps"),
    (["bench", "env", "--seed", "-2"], "--seed"),
    (["bench", "env", "--repeats", "0"], "--repeats"),
    (["bench", "train", "--steps", "-1"], "--steps"),
    (["demo", "--episodes", "0"], "--episodes"),
    (["demo", "--episodes", "201"], "--episodes"),
    (["demo", "--train-steps", "1999"], "--train-steps"),
    (["demo", "--seed", "-1"], "--seed"),
    (["prune", "--checkpoint", "c", "--out", "o", "--frames", "0"], "--frames"),
    (["prune", "--checkpoint", "c", "--out", "o", "--steps", "-1"], "--steps"),
    (["prune", "--checkpoint", "c", "--out", "o", "--rounds", "0"], "--rounds"),
    (["prune", "--checkpoint", "c", "--out", "o", "--seed", "-1"], "--seed"),
    (["debias", "--checkpoint", "c", "--out", "o", "--episodes", "-1"], "--episodes"),
    (["reproduce", "--preset", "smoke", "--out", "o", "--seeds=0,-1"], "--seeds"),
    (["reproduce", "--preset", "smoke", "--out", "o", "--seeds=,"], "--seeds"),
    (["scenarios", "show", "sim-0001", "--out", "x.png", "--width", "0"], "--width"),
    (["scenarios", "show", "sim-0001", "--out", "x.png", "--height", "-1"], "--height"),
    (["export", "--pretrained", "--out", "x.onnx", "--opset", "0"], "--opset"),
    (["export", "--pretrained", "--out", "x.onnx", "--opset", "99"], "--opset"),
])
def test_numbers_out_of_range_are_refused_while_parsing(argv, flag):
    # refused by the parser itself: nothing of the command has run (no env made, no file read or written)
    with pytest.raises(CLIError, match=f"argument {flag}: expected"):
        build_parser().parse_args(argv)


def test_in_range_numbers_still_parse():
    args = build_parser().parse_args(["reproduce", "--preset", "quick", "--out", "o", "--seeds", "0, 2,7"])
    assert args.seeds == (0, 2, 7)
    args = build_parser().parse_args(["train", "--algo", "reinforce", "--out", "r", "--eval-every", "0",
                                      "--seed", "0", "--steps", "1"])
    assert (args.eval_every, args.seed, args.steps) == (0, 0, 1)
    assert build_parser().parse_args(["demo", "--episodes", "200"]).episodes == 200


# --- paths that cannot be written --------------------------------------------------------------------------


def test_train_out_that_is_a_file_is_one_line(blocking_file, capsys):
    err = _one_line_exit_2(["train", *CARTPOLE, "--steps", "100", "--out", str(blocking_file)], capsys)
    assert f"--out {blocking_file}: it is a file, not a folder" in err
    assert blocking_file.read_text() == "not a folder\n"


@pytest.mark.parametrize("where", ["below_a_file", "proc"])
def test_train_out_that_cannot_be_made_is_one_line(where, blocking_file, capsys):
    out = blocking_file / "run" if where == "below_a_file" else Path("/proc/visnav-no-such-run")
    err = _one_line_exit_2(["train", *CARTPOLE, "--steps", "100", "--out", str(out)], capsys)
    assert f"--out {out}:" in err
    assert (f"{blocking_file} is a file, not a folder" if where == "below_a_file"
            else "cannot write it (No such file or directory)") in err


class _FullDisk:
    """A file handle whose write stores half the bytes and then fails as on a full disk (ENOSPC)."""

    def __init__(self, handle):
        self.handle = handle

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.handle.close()

    def write(self, data):
        self.handle.write(data[: len(data) // 2])
        self.handle.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as the OS says it: no file name


def _full_disk(monkeypatch, suffix: str = ""):
    """The atomic writes of :mod:`visnav.util` of files named ``*suffix`` fail on a full disk; other writes work.

    util's ``os`` is swapped for a copy whose ``fdopen`` hands out :class:`_FullDisk` handles, so nothing
    outside util.py sees the patch. The file is told by the name of its temporary file (``.NAME.RANDOM.tmp``),
    which Linux shows under /proc/self/fd.
    """
    def fdopen(fd, *args, **kwargs):
        handle = os.fdopen(fd, *args, **kwargs)
        temporary = os.readlink(f"/proc/self/fd/{fd}")
        return _FullDisk(handle) if Path(temporary).name.rsplit(".", 2)[0].endswith(suffix) else handle

    fake_os = types.SimpleNamespace(**{name: getattr(os, name) for name in dir(os) if not name.startswith("__")})
    fake_os.fdopen = fdopen
    monkeypatch.setattr(util, "os", fake_os)


def test_full_disk_while_checkpointing_is_one_line_and_keeps_the_checkpoints(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    assert main(["train", *CARTPOLE, "--steps", "400", "--set", "checkpoint_every=200", "--out", str(out)]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in (out / "checkpoints").iterdir() if p.is_file()}
    assert any(name.endswith(".safetensors") for name in before)
    _full_disk(monkeypatch, ".safetensors")  # the run's other files (config.yaml, metrics.csv) still fit
    err = _one_line_exit_2(["train", *CARTPOLE, "--resume", "--steps", "800", "--set", "checkpoint_every=200",
                            "--out", str(out)], capsys)
    assert f"--out {out}: cannot write {out / 'checkpoints'}" in err and "(No space left on device)" in err
    after = {p.name: p.read_bytes() for p in (out / "checkpoints").iterdir() if p.is_file()}
    assert after == before  # the saved checkpoints are intact and no partial (temporary) file is left


def test_full_disk_in_an_atomic_write_names_the_file_and_keeps_the_old_one(tmp_path, monkeypatch):
    path = tmp_path / "kept.json"
    util.atomic_write_text(path, "old")
    _full_disk(monkeypatch)
    with pytest.raises(OSError, match="No space left on device") as exc:
        util.atomic_write_text(path, "new")
    assert exc.value.errno == errno.ENOSPC and exc.value.filename == str(path)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["kept.json"]


def test_full_disk_while_recording_episodes_is_one_line(tmp_path, monkeypatch, capsys):
    import visnav.eval.records as records_module

    def full(path, trace):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # a write's error names no file

    monkeypatch.setattr(records_module, "append_jsonl", full)
    records = tmp_path / "episodes.jsonl"
    err = _one_line_exit_2(["evaluate", "--planner", "--suite", "sim", "--episodes", "1", "--json",  # no progress bar
                            "--records", str(records)], capsys)
    assert f"--records {records}: cannot write it (No space left on device)" in err


@pytest.mark.parametrize("where", ["below_a_file", "proc"])
def test_records_that_cannot_be_written_is_one_line(where, blocking_file, capsys):
    records = blocking_file / "e.jsonl" if where == "below_a_file" else Path("/proc/visnav-e.jsonl")
    err = _one_line_exit_2(["evaluate", "--planner", "--suite", "sim", "--episodes", "1", "--records",
                            str(records)], capsys)
    assert f"--records {records}:" in err


@pytest.mark.parametrize("where", ["below_a_file", "proc"])
def test_export_to_a_path_that_cannot_be_written_is_one_line(where, blocking_file, capsys):
    out = blocking_file / "policy.onnx" if where == "below_a_file" else Path("/proc/visnav-policy.onnx")
    err = _one_line_exit_2(["export", "--pretrained", "--out", str(out)], capsys)
    assert f"--out {out}: " in err
    assert (f"{blocking_file} is a file, not a folder" if where == "below_a_file"
            else "cannot write it (No such file or directory)") in err


@pytest.mark.parametrize("where", ["below_a_file", "proc"])
def test_scenarios_show_to_a_path_that_cannot_be_written_is_one_line(where, blocking_file, capsys):
    out = blocking_file / "scene.png" if where == "below_a_file" else Path("/proc/visnav-scene.png")
    err = _one_line_exit_2(["scenarios", "show", "sim-0001", "--out", str(out)], capsys)
    assert f"--out {out}: " in err
    assert (f"{blocking_file} is a file, not a folder" if where == "below_a_file"
            else "cannot write it (No such file or directory)") in err


def test_scenarios_show_writes_only_png(tmp_path, capsys):
    _one_line_exit_2(["scenarios", "show", "sim-0001", "--out", str(tmp_path / "scene.jpg2")], capsys)
    assert main(["scenarios", "show", "sim-0001", "--out", str(tmp_path / "scene.png")]) == 0
    assert (tmp_path / "scene.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["scene.png"]


def test_an_os_error_on_another_path_is_not_a_user_error(tmp_path):
    # only the user's own paths (the path, what is below it, a folder above it) make an OS error a user error:
    # one on another file, or one that names no file, is a bug and keeps its traceback
    out = tmp_path / "run"
    with pytest.raises(FileNotFoundError), writing_to("--out", out):
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(tmp_path / "elsewhere" / "x.json"))
    with pytest.raises(OSError, match="No space"), writing_to("--out", out):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    with pytest.raises(CLIError, match=f"--out {out}: cannot write {out / 'a' / 'b.json'} "), writing_to("--out", out):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(out / "a" / "b.json"))


def test_export_refuses_an_opset_the_exporter_silently_replaced(tmp_path, capsys):
    # the exporter cannot convert this policy down to opset 13; it used to write opset 18 and exit 0
    out = tmp_path / "policy.onnx"
    assert main(["export", "--pretrained", "--weights", "fp32", "--opset", "13", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    last = captured.err.strip().splitlines()[-1]  # the exporter's own log lines come before it
    assert last == ("error: --opset 13: this policy cannot be exported in it (the exporter fell back to 18; "
                    f"{out} removed)")
    assert captured.out == "" and not out.exists()


def test_python_api_rejects_what_the_cli_rejects():
    # the same bounds hold for callers of the library, not only for the command line
    from visnav.config import ConfigError
    from visnav.eval.runner import evaluate
    from visnav.train import train

    with pytest.raises(ValueError, match="episodes"):
        evaluate(lambda env: None, "sim", "test", episodes=-1, progress=False)
    with pytest.raises(ConfigError, match="seed"):
        train("improved-reinforce", "/nonexistent/never", seed=-1)
