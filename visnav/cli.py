"""The ``visnav`` command line. Every verb has ``--help``; errors print one line and exit 2.

Verbs live in :mod:`visnav.commands`, one module each, listed in ``VERBS``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from visnav.commands import CLIError
from visnav.config import ConfigError

VERBS = (
    "visnav.commands.bench",
    "visnav.commands.debias",
    "visnav.commands.demo",
    "visnav.commands.evaluate",
    "visnav.commands.export",
    "visnav.commands.reproduce",
    "visnav.commands.prune",
    "visnav.commands.scenarios",
    "visnav.commands.train",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage otherwise)
        raise CLIError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="visnav", description="Vision-based RL navigation for small driving robots.")
    sub = parser.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    for name in VERBS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        args.func(args)
    except (CLIError, ConfigError, ValueError, FileNotFoundError) as exc:
        text = str(exc).strip()
        print(f"error: {text.splitlines()[0] if text else type(exc).__name__}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
