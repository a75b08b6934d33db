"""One module per ``visnav`` verb; each has ``register(subparsers)`` adding its parser.

A module's parser sets ``func`` (called with the parsed args). User errors are raised as
:class:`visnav.commands.CLIError` (or ``ConfigError``/``ValueError``) and printed as one line.
"""


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""
