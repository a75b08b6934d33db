"""Every README snippet is true: its commands parse, its synopsis names real options, its Python runs and
gives what its comments say, and a figure it repeats is the same everywhere."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np

from visnav.cli import build_parser

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def _blocks(language: str) -> list[str]:
    """The fenced blocks opened with ```` ```LANGUAGE ```` (an empty language: a bare fence)."""
    blocks, current, inside = [], [], None
    for line in README.splitlines():
        if line.startswith("```"):
            if inside is None:
                inside, current = line[3:].strip(), []
            else:
                if inside == language:
                    blocks.append("\n".join(current) + "\n")
                inside = None
        elif inside is not None:
            current.append(line)
    return blocks


def _commands() -> list[list[str]]:
    """The ``visnav`` command lines of the bash blocks, continuations joined, comments dropped."""
    out = []
    for block in _blocks("bash"):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0].endswith("bin/visnav"):
                out.append(words[1:])
    return out


def test_every_command_in_the_readme_parses():
    commands = _commands()
    assert len(commands) >= 10
    parser = build_parser()
    for argv in commands:
        args = parser.parse_args(argv)  # a CLIError (one line, exit 2) names what is wrong
        assert callable(args.func), argv


def _options(parser) -> dict[str, set[str]]:
    verbs = parser._subparsers._group_actions[0].choices  # noqa: SLF001 - argparse has no public accessor
    out = {}
    for verb, sub in verbs.items():
        names = {o for a in sub._actions for o in a.option_strings}  # noqa: SLF001
        for action in sub._actions:  # noqa: SLF001 - the options of `scenarios list|show` count too
            for child in (getattr(action, "choices", None) or {}).values() if hasattr(action, "add_parser") else ():
                names |= {o for a in child._actions for o in a.option_strings}  # noqa: SLF001
        out[verb] = names
    return out


def test_the_command_synopsis_names_only_real_options():
    synopsis = next(b for b in _blocks("") if b.lstrip().startswith("visnav demo"))
    options = _options(build_parser())
    verb, listed = None, set()
    for line in synopsis.splitlines():
        code = line.split("#")[0]
        if code.startswith("visnav "):
            verb = code.split()[1]
            listed.add(verb)
        for option in re.findall(r"(--[a-z][a-z-]*)", code):
            assert option in options[verb], f"{verb} {option}"
    assert listed == set(options)  # every verb is listed


def test_the_python_example_runs_and_does_what_its_comments_say():
    (example,) = [b for b in _blocks("python") if "gym.make(" in b]
    scope: dict = {}
    exec(compile(example, "README.md", "exec"), scope)  # noqa: S102 - the README's own example
    try:
        assert scope["obs"]["rgb"].shape[0] == 16  # the vector env's observations: one row per instance
        assert scope["frame"].ndim == 3 and scope["frame"].dtype == np.uint8
        frame0 = scope["frame0"]
        assert isinstance(frame0, np.ndarray) and frame0.ndim == 3 and frame0.shape[2] == 3  # one frame
        assert scope["env"].unwrapped.observation_space["rgb"].shape == (3, 64, 64)
        assert 0 <= int(scope["action"]) < 6  # the pretrained agent acts on the env made from its env_kwargs
    finally:
        scope["drive"].close()
        scope["vec"].close()
        scope["env"].close()


def test_a_figure_the_readme_repeats_is_the_same_everywhere():
    planner = re.findall(r"planner[^\d%]{0,70}?(\d{2,3}\.\d) %", README)
    assert len(planner) >= 3 and len(set(planner)) == 1, planner
    make_run = re.findall(r"(\d+\.\d) min", README.split("## Using the environments")[0])
    assert make_run and make_run[0] == "6.8", make_run
