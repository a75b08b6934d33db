"""One module per ``visnav`` verb; each has ``register(subparsers)`` adding its parser.

A module's parser sets ``func`` (called with the parsed args). User errors are raised as
:class:`visnav.commands.CLIError` (or :class:`~visnav.config.ConfigError` /
:class:`~visnav.algos.checkpoint.CheckpointError`) and printed as one line by :mod:`visnav.cli`; a
file named on the command line that cannot be read is a ``CLIError`` naming it, and so is an OS error
on a path the command writes to (:func:`writing_to`). Numeric options check their range when they are
parsed (:func:`int_range`, :func:`seed_list`). Anything else is a bug and shows its traceback.

Imports: every ``visnav`` call builds the parsers of all verbs, so a verb module imports what its
command runs (torch, numba-compiled simulator, pandas: seconds) inside its run function, not at the
top; ``visnav --help`` and a bad argument answer at once.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import yaml

from visnav.config import ConfigError, parse_yaml, set_dotted


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""


def int_range(minimum: int, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``minimum..maximum`` (no upper bound when ``maximum`` is ``None``).

    A count, a number of steps or a seed outside its range is refused while parsing (one line, exit 2) rather
    than reaching code where ``-1`` becomes a Python slice or ``0`` an empty evaluation.
    """
    wanted = f"an integer >= {minimum}" if maximum is None else f"an integer in {minimum}..{maximum}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {value}")
        return value

    return parse


#: counts (episodes, steps, threads, ...): at least 1
count = int_range(1)
#: seeds: NumPy and Gymnasium take no negative seed
seed = int_range(0)


def _int_list(item: Callable[[str], int], what: str) -> Callable[[str], tuple[int, ...]]:
    def parse(text: str) -> tuple[int, ...]:
        values = tuple(item(s.strip()) for s in text.split(",") if s.strip())
        if not values:
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
        return values

    parse.__doc__ = f"An argparse ``type``: comma-separated {what}."
    return parse


#: comma-separated seeds, each an integer >= 0 (a preset itself refuses repeats)
seed_list = _int_list(seed, "seeds")
#: comma-separated counts, each an integer >= 1
count_list = _int_list(count, "counts")


def _related(name: Any, path: Path) -> Path | None:
    """``name`` (an OSError's file name) as an absolute path if it is ``path``, inside it or a folder above it."""
    if not isinstance(name, (str, os.PathLike)):
        return None  # no name, or a file descriptor
    culprit = Path(os.path.abspath(name))
    return culprit if culprit == path or path in culprit.parents or culprit in path.parents else None


@contextlib.contextmanager
def writing_to(flag: str, path: str | Path | None) -> Iterator[None]:
    """Turns an OS error on the user's output ``path`` into a one-line :class:`CLIError` naming ``flag``, the path and
    the reason: a folder that is a file, a place that cannot be written, a full disk.

    An OS error counts when the file it names is ``path``, lies under it (a checkpoint in a run folder) or is a
    folder above it (a file in the way). Other OS errors (none of the user's paths; no file named) propagate
    with their traceback. :func:`visnav.util.atomic_write_bytes` names the file it was writing (see
    :func:`visnav.util.errors_name`), so a full disk while writing a checkpoint is reported too.

    Args:
        flag: the option that named ``path`` (``--out``).
        path: the file or folder the command writes; ``None`` (an optional output not asked for) guards nothing.

    Raises:
        CLIError: an OS error on ``path``.
    """
    if path is None:
        yield
        return
    target = Path(os.path.abspath(path))
    try:
        yield
    except OSError as exc:
        culprit = _related(exc.filename, target) or _related(exc.filename2, target)
        if culprit is None:
            raise
        # mkdir on a file, open below one: name the file in the way, which strerror ("File exists") does not
        blocker = next((p for p in (culprit, *culprit.parents) if p.exists() and not p.is_dir()), None) \
            if isinstance(exc, (FileExistsError, NotADirectoryError)) else None
        if blocker is not None:
            reason = f"{'it' if blocker == target else blocker} is a file, not a folder"
        else:
            what = "it" if culprit == target else str(culprit)
            reason = f"cannot write {what} ({exc.strerror or exc})"
        raise CLIError(f"{flag} {path}: {reason}") from exc


def print_metrics(summary: dict[str, Any], as_json: bool) -> None:
    """Prints an evaluation's metrics: one strict JSON object (a metric that cannot be computed, NaN, is
    ``null``), or one aligned line per metric."""
    if as_json:
        print(json.dumps({k: None if isinstance(v, float) and v != v else v for k, v in summary.items()}))
        return
    for key, value in summary.items():
        print(f"{key:28s} {value:.3f}" if isinstance(value, float) else f"{key:28s} {value}")


def parse_assignments(items: list[str], flag: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` options as a nested dict: values are parsed as YAML, dotted keys nest
    (``env_kwargs.width=32`` → ``{"env_kwargs": {"width": 32}}``).

    Raises:
        CLIError: an item without ``=`` or a value that is not YAML, naming ``flag``.
    """
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise CLIError(f"{flag} expects KEY=VALUE, got {item!r}")
        key, raw = item.split("=", 1)
        try:
            value = parse_yaml(raw)
        except yaml.YAMLError as exc:
            raise CLIError(f"{flag} {key}: cannot parse {raw!r}") from exc
        set_dotted(out, key, value)
    return out


def add_policy_source(parser: argparse.ArgumentParser, checkpoint_help: str,
                      planner: bool = False) -> argparse._MutuallyExclusiveGroup:
    """The required ``--checkpoint PATH | --pretrained`` choice (and ``--planner`` when ``planner``), and the
    ``--trust-env-module`` opt-in that :func:`load_agent_arg` reads.

    Args:
        parser: the verb's parser.
        checkpoint_help: what ``--checkpoint`` accepts for this verb.
        planner: also offer ``--planner`` (the privileged classical planner).
    """
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--checkpoint", help=checkpoint_help)
    who.add_argument("--pretrained", action="store_true",
                     help="the pretrained policy shipped with visnav (visnav/assets/pretrained, see its MODEL_CARD.md)")
    if planner:
        who.add_argument("--planner", action="store_true", help="the privileged classical planner")
    add_trust_env_module(parser)
    return who


def add_trust_env_module(parser: argparse.ArgumentParser) -> None:
    """The ``--trust-env-module`` opt-in of a verb that loads a checkpoint."""
    parser.add_argument("--trust-env-module", action="store_true",
                        help="let a checkpoint whose env is module:EnvId import that module (runs its code; refused "
                             "without this flag: only visnav's own modules are imported when loading)")


def policy_source(args: argparse.Namespace) -> str:
    """What :func:`add_policy_source`'s options name: the checkpoint path or ``"pretrained"``."""
    return "pretrained" if args.pretrained else args.checkpoint


def load_agent_arg(args: argparse.Namespace, decision: Any = None) -> Any:
    """:func:`visnav.load_agent` of the ``--checkpoint`` / ``--pretrained`` choice (with an optional decision
    rule, :class:`visnav.envs.decision.DecisionRule`).

    Raises:
        CLIError: a missing or bad checkpoint, or a decision rule the checkpoint's algorithm cannot take.
    """
    # lazy: both import torch, which building the parser (every visnav call) must not
    from visnav.agents import load_agent
    from visnav.algos.checkpoint import CheckpointError

    try:
        return load_agent(policy_source(args), decision, trust_env_module=args.trust_env_module)
    except (CheckpointError, ConfigError) as exc:
        raise CLIError(str(exc)) from exc
