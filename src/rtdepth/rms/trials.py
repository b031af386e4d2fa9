"""Trials: hashing of resolved trial configurations and the on-disk cache ``OUT/trials/<hash>/``.

A trial is a pure function of its *spec*, a JSON mapping that holds everything that changes its result: the
kind (``train``, ``eval``, ``compress``, ``bench``), the model, the data identity, the recipe, the loss, the
training budget, the seed, the trial format version, and — for a trial that consumes another's output — the
``parent`` trial's hash. Its hash is ``sha256`` of the canonical JSON (sorted keys, no spaces) of the spec,
first 16 hex digits:

    h = sha256(json.dumps(spec, sort_keys=True, separators=(",", ":"))).hexdigest()[:16]

so the same configuration always maps to the same folder and any relevant change to another. A trial's folder::

    OUT/trials/<h>/spec.json      the spec (written when the trial first starts)
    OUT/trials/<h>/attempts.log   one line per start (the kill-and-resume tests count them)
    OUT/trials/<h>/result.json    written atomically when it finishes: its presence means "done"
    OUT/trials/<h>/error.json     the last failure (a failed trial is retried by the next search)
    OUT/trials/<h>/...            what the trial produced (run/, artifact/, model/)

Paths inside ``result.json`` are relative to the trial's folder, so a search folder can be moved.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Mapping

from ..utils import write_json_atomic

TRIAL_FORMAT = 1
"""Bumped whenever a trial body changes what it computes, so that old cached results are not reused."""

RESULT_NAME = "result.json"
SPEC_NAME = "spec.json"
ERROR_NAME = "error.json"
ATTEMPTS_NAME = "attempts.log"
HASH_LENGTH = 16
KINDS = ("train", "eval", "compress", "bench")


def _check_json(obj: Any, where: str = "spec") -> None:
    """Refuse values that canonical JSON cannot hold exactly (NaN, inf, sets, objects)."""
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: key {k!r} is not a string")
            _check_json(v, f"{where}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_json(v, f"{where}[{i}]")
    elif isinstance(obj, float):
        if not math.isfinite(obj):
            raise ValueError(f"{where}: {obj} is not a finite number")
    elif not (obj is None or isinstance(obj, (str, int, bool))):
        raise TypeError(f"{where}: {type(obj).__name__} is not a JSON value")


def canonical_json(obj: Any) -> str:
    """The canonical JSON text of ``obj``: sorted keys, no whitespace, UTF-8, tuples as lists."""
    _check_json(obj)
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def trial_hash(spec: Mapping[str, Any]) -> str:
    """The 16-hex-digit hash of a trial spec (see the module docstring); the spec needs a known ``kind``."""
    if not isinstance(spec, Mapping):
        raise TypeError(f"a trial spec must be a mapping, got {type(spec).__name__}")
    if spec.get("kind") not in KINDS:
        raise ValueError(f"trial spec: 'kind' must be one of {list(KINDS)}, got {spec.get('kind')!r}")
    return hashlib.sha256(canonical_json(spec).encode()).hexdigest()[:HASH_LENGTH]


def file_digest(path: str | os.PathLike) -> str:
    """``sha256`` of a file's bytes (read in 1 MiB chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def folder_digest(path: str | os.PathLike) -> str:
    """``sha256`` over the relative names and contents of every file under ``path`` (sorted): the identity of
    a model folder given as ``pretrained``, so that new weights at the same path are a different trial."""
    root = Path(path)
    if root.is_file():
        return file_digest(root)
    h = hashlib.sha256()
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        h.update(str(p.relative_to(root)).encode() + b"\0" + file_digest(p).encode() + b"\0")
    return h.hexdigest()


class TrialStore:
    """The trial cache under ``root`` (``OUT/trials``)."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)

    def dir(self, h: str) -> Path:
        return self.root / h

    def load(self, h: str) -> dict[str, Any] | None:
        """The finished result of trial ``h``, or ``None`` when it has not finished (or its file is unreadable)."""
        path = self.dir(h) / RESULT_NAME
        if not path.is_file():
            return None
        try:
            result = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None  # cannot happen with atomic writes; a hand-edited file is treated as unfinished
        if not isinstance(result, dict) or result.get("hash") != h:
            return None
        return result

    def done(self, h: str) -> bool:
        return self.load(h) is not None

    def begin(self, h: str, spec: Mapping[str, Any]) -> Path:
        """Create the trial's folder, write its spec and count one attempt; returns the folder."""
        d = self.dir(h)
        d.mkdir(parents=True, exist_ok=True)
        if not (d / SPEC_NAME).is_file():
            write_json_atomic(d / SPEC_NAME, dict(spec))
        with open(d / ATTEMPTS_NAME, "a") as fh:
            fh.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} pid={os.getpid()}\n")
        return d

    def attempts(self, h: str) -> int:
        path = self.dir(h) / ATTEMPTS_NAME
        return len(path.read_text().splitlines()) if path.is_file() else 0

    def save(self, h: str, result: Mapping[str, Any]) -> dict[str, Any]:
        """Write ``result.json`` atomically (``hash`` added); clears an earlier ``error.json``."""
        out = {"hash": h, **dict(result)}
        write_json_atomic(self.dir(h) / RESULT_NAME, out)
        err = self.dir(h) / ERROR_NAME
        if err.is_file():
            err.unlink()
        return out

    def fail(self, h: str, error: str) -> dict[str, Any]:
        """Record a failure (``error.json``); a failed trial is not done and is retried by the next search."""
        rec = {"hash": h, "status": "failed", "error": error, "time": time.strftime("%Y-%m-%dT%H:%M:%S")}
        self.dir(h).mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.dir(h) / ERROR_NAME, rec)
        return rec
