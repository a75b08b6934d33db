"""One module per ``visnav`` verb; each has ``register(subparsers)`` adding its parser.

A module's parser sets ``func`` (called with the parsed args). User errors are raised as
:class:`visnav.commands.CLIError` (or :class:`~visnav.config.ConfigError` /
:class:`~visnav.algos.checkpoint.CheckpointError`) and printed as one line by :mod:`visnav.cli`; a
file named on the command line that cannot be read is a ``CLIError`` naming it. Anything else is a
bug and shows its traceback.

Imports: every ``visnav`` call builds the parsers of all verbs, so a verb module imports what its
command runs (torch, numba-compiled simulator, pandas: seconds) inside its run function, not at the
top; ``visnav --help`` and a bad argument answer at once.
"""

from __future__ import annotations

import argparse
from typing import Any

import yaml

from visnav.config import ConfigError, parse_yaml


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""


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
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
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
    parser.add_argument("--trust-env-module", action="store_true",
                        help="let a checkpoint whose env is module:EnvId import that module (runs its code; refused "
                             "without this flag: only visnav's own modules are imported when loading)")
    return who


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
