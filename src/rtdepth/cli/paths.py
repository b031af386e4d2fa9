"""Checks of paths given on the command line, made before any work starts (one line, exit 2, no traceback)."""

from __future__ import annotations

from pathlib import Path

from .console import fail


def check_output_file(path: Path | None, option: str, example: str = "result.json") -> None:
    """Exit with a usage error unless ``path`` (the value of ``option``) can be written as a file: it must
    not be a folder nor lie under a file. ``None`` (option not given) passes."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        fail(f"{option} {path}: is a folder; give a file name, e.g. {path / example}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                fail(f"{option} {path}: cannot write under {parent}, which is a file")
            break
