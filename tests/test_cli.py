"""CLI behaviour: help on every verb, one-line errors with exit code 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from visnav.cli import build_parser, main


def test_every_verb_has_help(capsys):
    parser = build_parser()
    verbs = parser._subparsers._group_actions[0].choices  # noqa: SLF001 - argparse has no public accessor
    assert {"bench", "demo"} <= set(verbs)
    for verb in verbs:
        with pytest.raises(SystemExit) as exc:
            main([verb, "--help"])
        assert exc.value.code == 0
        out = capsys.readouterr().out
        assert "usage: visnav" in out and "--" in out


@pytest.mark.parametrize("argv", [["nosuchverb"], ["bench", "foo"], ["demo", "--episodes", "many"], []])
def test_bad_input_is_one_line_exit_2(argv):
    proc = subprocess.run([sys.executable, "-m", "visnav.cli", *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:")
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("argv", [["evaluate", "--checkpoint", "no/such/run", "--suite", "sim", "--episodes", "1"],
                                  ["train", "--algo", "improved-reinforce", "--out", "unused", "--config",
                                   "no/such/config.yaml"]])
def test_missing_user_file_is_one_line_exit_2(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error:") and "no/such/" in err, err


@pytest.mark.parametrize("bug", [ValueError("internal bug"), RuntimeError("internal bug"), KeyError("internal bug")])
def test_internal_bug_propagates_from_main(bug, monkeypatch):
    import visnav.commands.scenarios as scenarios

    def broken(args):
        raise bug

    monkeypatch.setattr(scenarios, "_list", broken)  # build_parser (inside main) picks up the patched verb
    with pytest.raises(type(bug), match="internal bug"):
        main(["scenarios", "list"])


def test_internal_bug_shows_its_traceback():
    code = ("import sys, visnav.commands.scenarios as s\n"
            "def broken(args):\n    raise ValueError('internal bug')\n"
            "s._list = broken\n"
            "from visnav.cli import main\nsys.exit(main(['scenarios', 'list']))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1  # Python's own exit code for an uncaught exception, not the user-error 2
    assert "Traceback" in proc.stderr and "ValueError: internal bug" in proc.stderr
    assert "error: internal bug" not in proc.stderr


def _one_line_exit_2(argv, capsys) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and captured.err.startswith("error:"), captured.err
    return captured.err


def test_abbreviated_options_are_refused(tmp_path, capsys):
    # `--record` once matched `--records` and the folder ended in an IsADirectoryError traceback
    err = _one_line_exit_2(["evaluate", "--planner", "--suite", "sim", "--episodes", "1", "--record", str(tmp_path)],
                           capsys)
    assert "unrecognized arguments: --record" in err
    parser = build_parser()
    verbs = parser._subparsers._group_actions[0].choices  # noqa: SLF001 - argparse has no public accessor
    assert not parser.allow_abbrev and not any(p.allow_abbrev for p in verbs.values())
    _one_line_exit_2(["scenarios", "list", "--spl", "test"], capsys)  # a sub-subparser too


def test_records_naming_a_folder_is_one_line_exit_2(tmp_path, capsys):
    err = _one_line_exit_2(["evaluate", "--planner", "--suite", "sim", "--episodes", "1", "--records", str(tmp_path)],
                           capsys)
    assert f"--records {tmp_path}: cannot write it" in err


def test_closed_pipe_ends_quietly():
    # `visnav scenarios list | head -1`: the reader leaves after one line while ~1,000 rows are still to come
    proc = subprocess.Popen([sys.executable, "-m", "visnav.cli", "scenarios", "list"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout.readline().startswith(b"| id |")
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert err == "", err
