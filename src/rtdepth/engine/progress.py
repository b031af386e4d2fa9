"""One rich progress bar style for the long engine commands (train, eval, predict)."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                           TimeRemainingColumn)

console = Console(stderr=True)


def make_progress(enabled: bool = True, *extra: TextColumn) -> Progress:
    """A rich ``Progress`` (description, bar, n/N, elapsed, remaining, extra columns); silent if not enabled."""
    return Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TimeRemainingColumn(), *extra, console=console,
                    disable=not enabled, transient=False)
