"""One console helper for every command: messages on stderr, results on stdout, one-line errors.

Exit codes (documented in the README, the same for every command):

- ``0`` — success;
- ``1`` — the command ran but some inputs failed (a batch job skipped bad items and says how many), or
  nothing could be done;
- ``2`` — bad usage or input: an unknown option value, a missing or unreadable file, an invalid config.
"""

from __future__ import annotations

from typing import NoReturn

import typer
from rich.console import Console
from rich.markup import escape

EXIT_OK = 0
EXIT_SOME_FAILED = 1
EXIT_USAGE = 2

#: human-facing messages, progress and errors
err = Console(stderr=True)
#: results a user may pipe (tables, JSON)
out = Console()


def fail(message: object, code: int = EXIT_USAGE) -> NoReturn:
    """Print ``error: message`` (one line, markup-safe) on stderr and exit with ``code``."""
    err.print(f"[red]error:[/] {escape(str(message))}", soft_wrap=True, highlight=False)
    raise typer.Exit(code)


def flag(name: str) -> str:
    """The command-line spelling of parameter ``name``: ``batch_size`` → ``--batch-size``."""
    return "--" + name.replace("_", "-")


def check_finite_options(**values: object) -> None:
    """Exit with a usage error naming the flag when a numeric option (given, not ``None``) is NaN or ±inf:
    typer's float options accept ``nan`` and ``inf``, which pass every ``> 0`` check."""
    from ..utils import OptionError, check_finite

    for name, value in values.items():
        if value is None:
            continue
        try:
            check_finite(name, value)
        except OptionError as err:
            fail(err.with_names(flag))


def warn(message: object) -> None:
    """Print ``warning: message`` on stderr."""
    err.print(f"[yellow]warning:[/] {escape(str(message))}", soft_wrap=True, highlight=False)


def info(message: object) -> None:
    """Print a plain notice on stderr (markup-safe)."""
    err.print(escape(str(message)), soft_wrap=True, highlight=False)
