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


def test_demo_writes_gifs_and_maps(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--width", "32", "--height", "32"]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path.resolve()) in out
    gifs = sorted(tmp_path.glob("*.gif"))
    pngs = sorted(tmp_path.glob("*_map.png"))
    assert len(gifs) == 4 and len(pngs) == 4
    assert all(p.stat().st_size > 1000 for p in gifs + pngs)
    # the scripted lane keeper finishes the empty straight road
    assert "VisNav-Straight-v0#0" in out and "goal" in out.split("VisNav-Straight-v0#0")[1].splitlines()[0]


def test_scenarios_list_json_has_spec_fields(capsys):
    import json

    assert main(["scenarios", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 1000
    fields = {"id", "split", "layout_kind", "layout", "obstacle_type", "lighting", "weather", "n_dynamic", "seed"}
    assert all(fields <= set(r) for r in rows)
    assert sum(r["split"] == "test" for r in rows) == 200
    assert {r["layout_kind"] for r in rows} == {"straight", "curve", "dense"}


def test_scenarios_show_writes_png(tmp_path, capsys):
    out = tmp_path / "inst.png"
    assert main(["scenarios", "show", "sim-0007", "--out", str(out)]) == 0
    import cv2

    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 500
    assert main(["scenarios", "show", "sim-99999", "--out", str(out)]) == 2


def test_yaml_reads_exponents_without_a_dot_as_numbers():
    from visnav.config import parse_yaml

    assert parse_yaml("lr: 5e-4") == {"lr": 5e-4}  # YAML 1.1 alone would give the string "5e-4"
    assert parse_yaml("a: 1.5E+3\nb: .5\nc: '5e-4'\nd: 12") == {"a": 1500.0, "b": 0.5, "c": "5e-4", "d": 12}
