"""The ``visnav`` command line. Every verb has ``--help``.

Verbs live in :mod:`visnav.commands`, one module each, listed in ``VERBS``.

Expected errors — bad command-line input (:class:`~visnav.commands.CLIError`: a number out of range is
refused by the parser, and commands raise it for a user-named file that cannot be read or a path that
cannot be written, see :func:`visnav.commands.writing_to`), a bad config (:class:`~visnav.config.ConfigError`)
or a bad checkpoint file (:class:`~visnav.algos.checkpoint.CheckpointError`) — print one line
``error: ...`` and exit with code 2. Any other exception is a bug and propagates with its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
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
    "visnav.commands.ros2",
    "visnav.commands.scenarios",
    "visnav.commands.sweep",
    "visnav.commands.train",
)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:
        # no abbreviations: a mistyped option (`--record DIR`) must not be taken for a longer one (`--records`)
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage otherwise)
        raise CLIError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="visnav", description="Vision-based RL navigation for small driving robots.")
    sub = parser.add_subparsers(dest="verb", required=True, parser_class=_Parser)
    for name in VERBS:
        importlib.import_module(name).register(sub)
    return parser


def is_user_error(exc: BaseException) -> bool:
    """Whether ``exc`` is an expected error (bad input, config or file) rather than a bug."""
    if isinstance(exc, (CLIError, ConfigError)):
        return True
    # lazy: the checkpoint module imports torch (~2 s), which a command that fails before loading a
    # checkpoint (or `--help`) should not pay for; a CheckpointError can only exist once it is imported
    checkpoint = sys.modules.get("visnav.algos.checkpoint")
    return checkpoint is not None and isinstance(exc, checkpoint.CheckpointError)


def main(argv: Sequence[str] | None = None) -> int:
    """Runs ``visnav ARGV``; returns the exit code (0, 2 for an expected error, 130 when interrupted, 141 when
    the reader of its output went away, as in ``visnav scenarios list | head``).

    Options must be spelled out in full (no argparse abbreviations).

    Raises:
        Exception: any exception that :func:`is_user_error` does not accept, with its traceback.
    """
    try:
        args = build_parser().parse_args(argv)
        args.func(args)
        sys.stdout.flush()  # here, not at exit: a closed pipe must end in the handler below
    except BrokenPipeError:
        # the reader stopped reading (`| head`): stop quietly, like other command-line tools; stdout goes to
        # /dev/null so that Python's flush at exit does not report the same closed pipe again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, the status of a tool that the signal ended
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not is_user_error(exc):
            raise
        text = str(exc).strip()
        print(f"error: {text.splitlines()[0] if text else type(exc).__name__}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
