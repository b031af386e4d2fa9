"""Checks of paths given on the command line, made before any work starts (one line, exit 2, no traceback),
and the one way a command writes its JSON result (atomic, standard JSON, never losing the finished work).

A destination is usable when it is not in the way of itself (a folder where a file goes, a file where a
folder goes), nothing on its way is a file, and the nearest folder that exists accepts a new file — probed
by creating and removing one, since ``os.access`` says yes to root on a folder without write permission
and only the write itself tells a read-only filesystem.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from .console import EXIT_USAGE, fail


def _label(option: str, path: Path) -> str:
    """``--out DIR`` for a flag, ``out=DIR`` for a config key (``option`` ending in ``=``)."""
    return f"{option}{path}" if option.endswith("=") else f"{option} {path}"


def _nearest_existing(path: Path) -> Path | None:
    for parent in path.parents:
        if parent.exists():
            return parent
    return None


def unwritable_reason(folder: Path) -> str | None:
    """Why no file can be created in the existing folder ``folder`` (``None``: it can)."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".rtdepth-probe-", dir=folder)
    except OSError as err:
        return (err.strerror or str(err)).lower()
    os.close(fd)
    os.unlink(probe)
    return None


def _check_parents(path: Path, option: str, what: str) -> None:
    parent = _nearest_existing(path)
    if parent is None:
        return
    if not parent.is_dir():
        fail(f"{_label(option, path)}: cannot {what} under {parent}, which is a file")
    why = unwritable_reason(parent)
    if why is not None:
        fail(f"{_label(option, path)}: cannot {what} in {parent} ({why})")


def check_output_file(path: Path | None, option: str, example: str = "result.json") -> None:
    """Exit with a usage error unless ``path`` (the value of ``option``) can be written as a file: it must
    not be a folder nor lie under a file, and its folder must accept a new file. ``None`` passes."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        fail(f"{_label(option, path)}: is a folder; give a file name, e.g. {path / example}")
    _check_parents(path, option, "write a file")


def check_output_folder(path: Path | None, option: str = "--out", *, must_not_exist: bool = False,
                        hint: str = "") -> None:
    """Exit with a usage error unless ``path`` can be used as an output folder: not an existing file, not
    under a file, writable (probed) — and, with ``must_not_exist``, not there yet (``hint`` says what to do)."""
    if path is None:
        return
    path = Path(path)
    if path.exists() and not path.is_dir():
        fail(f"{_label(option, path)}: is an existing file, not a folder")
    if path.is_dir():
        if must_not_exist and any(path.iterdir()):
            fail(f"{_label(option, path)}: already exists{'; ' + hint if hint else ''}")
        why = unwritable_reason(path)
        if why is not None:
            fail(f"{_label(option, path)}: cannot write into this folder ({why})")
        return
    _check_parents(path, option, "create a folder")


def write_json_output(path: Path, obj: Any, option: str = "--json") -> None:
    """Write a command's JSON result to ``path`` (atomically; undefined metrics — NaN — as ``null``).

    If the write fails at the end anyway (the disk filled up meanwhile), the result is kept in a temporary
    file that the one-line error names, and the command exits 2."""
    from ..utils import write_json_atomic

    try:
        write_json_atomic(path, obj)
    except OSError as err:
        kept = ""
        try:
            fd, spare = tempfile.mkstemp(prefix="rtdepth-", suffix=".json")
            os.close(fd)
            write_json_atomic(spare, obj)
            kept = f"; the result is kept in {spare}"
        except OSError:
            pass
        fail(f"{_label(option, path)}: cannot write ({(err.strerror or str(err)).lower()}){kept}", EXIT_USAGE)


def finish_batch(items: Any, fn: Any, result: Any, bar: Any, task: Any, manifest: Path, record: Any) -> None:
    """Run a ``degrade`` / ``restore`` batch and write its manifest (``record()``, the JSON object) into
    ``--out``; when an output cannot be written the batch stops at once and the manifest still lists the images
    already written, then one error line (exit 2)."""
    from ..perception.batch import OutputWriteError, run_batch

    stopped: OutputWriteError | None = None
    try:
        run_batch(items, fn, result, bar, task)
    except OutputWriteError as err:
        stopped = err
    write_json_output(manifest, record(), "--out")
    if stopped is not None:
        fail(f"--out {stopped}; stopped after {result.processed} image(s), listed in {manifest}")


def check_data_option(spec: str | None, split: str | None, option: str) -> None:
    """Exit with a usage error unless the ``KIND:ROOT`` dataset ``spec`` of ``option`` opens (with ``split``;
    ``None`` or ``''``: the whole dataset) and holds at least one frame — said before any model loads."""
    if spec is None:
        return
    from ..data.readers import load_dataset, parse_data_spec

    try:
        kind, root = parse_data_spec(spec)
        n = len(load_dataset(kind, root, split=split or None))
    except (FileNotFoundError, ValueError, KeyError) as err:
        fail(f"{option} {spec}: {err}")
    if n == 0:
        fail(f"{option} {spec}: the dataset{f' split {split!r}' if split else ''} has no frames")
