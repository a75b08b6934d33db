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
