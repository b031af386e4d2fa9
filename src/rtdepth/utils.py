"""Small helpers shared by every layer: atomic file writes, reading a JSON object, seeding, size parsing, option
errors that name their field, the one finite-number check."""

from __future__ import annotations

import json
import math
import os
import random
import string
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Generic, Iterator, TypeVar

import numpy as np

T = TypeVar("T")


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path`` atomically.

    A crash mid-write leaves the old file (or none), never a truncated one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():  # mkstemp creates 0600; give the file the usual umask-based mode
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int = 2, *, strict: bool = False) -> None:
    """Write ``obj`` as standard JSON to ``path`` atomically (keys kept in insertion order) — the one JSON
    writer of rtdepth.

    NaN and ±inf have no JSON spelling (``json.dumps`` would write a bare ``NaN`` that other parsers refuse):
    they are written as ``null`` (an undefined metric), or, with ``strict``, refused with a ``ValueError``
    naming where the value is (for files whose every number must be defined, such as configs)."""
    if strict:
        bad = _first_non_finite(obj, "")
        if bad is not None:
            raise ValueError(f"{path}: cannot write {bad[1]} at {bad[0] or 'the top level'} as JSON")
    else:
        obj = finite_or_none(obj)
    write_bytes_atomic(path, (json.dumps(obj, indent=indent, allow_nan=False) + "\n").encode())


def json_line(obj: Any, default: Callable[[Any], Any] | None = None) -> str:
    """One JSON Lines record (with its newline): standard JSON, non-finite floats as ``null``."""
    return json.dumps(finite_or_none(obj), allow_nan=False, default=default) + "\n"


def _first_non_finite(obj: Any, where: str) -> tuple[str, float] | None:
    if isinstance(obj, float):
        return None if math.isfinite(obj) else (where, obj)
    if isinstance(obj, dict):
        items: Any = obj.items()
    elif isinstance(obj, (list, tuple)):
        items = enumerate(obj)
    else:
        return None
    for k, v in items:
        found = _first_non_finite(v, f"{where}.{k}" if where else str(k))
        if found is not None:
            return found
    return None


def finite_or_none(obj: Any) -> Any:
    """``obj`` with every non-finite float (an undefined metric, say) replaced by ``None`` (JSON ``null``)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj


def load_torch_file(path: str | os.PathLike, what: str = "checkpoint") -> Any:
    """``torch.load`` of an rtdepth file (checkpoint, cache) on the CPU; a truncated or foreign file is a
    ``ValueError`` naming ``path`` and ``what`` it should be — the one rule of every reader of such files."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError:
        raise
    except Exception as err:  # noqa: BLE001 - zip, pickle, EOF and runtime errors all mean "unreadable"
        raise ValueError(f"{path}: cannot read {what} (truncated or not a PyTorch file: "
                         f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from None


def load_safetensors_file(path: str | os.PathLike, what: str = "weights") -> dict[str, Any]:
    """``safetensors.torch.load_file``; a truncated or foreign file is a ``ValueError`` naming ``path``."""
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except FileNotFoundError:
        raise
    except Exception as err:  # noqa: BLE001 - SafetensorError, OSError, …: all mean "unreadable"
        raise ValueError(f"{path}: cannot read {what} (truncated or not a safetensors file: "
                         f"{str(err).splitlines()[0] if str(err) else type(err).__name__})") from None


def read_json_object(path: str | os.PathLike, error: type[Exception] = ValueError) -> dict[str, Any]:
    """The JSON object in file ``path``; invalid JSON or another top-level type raises ``error`` naming the file."""
    path = Path(path)
    try:
        obj = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise error(f"{path}: not valid JSON ({err})") from err
    if not isinstance(obj, dict):
        raise error(f"{path}: expected a JSON object, got {type(obj).__name__}")
    return obj


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and PyTorch RNGs."""
    import torch

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def parse_size(text: str) -> tuple[int, int]:
    """Parse ``"WIDTHxHEIGHT"`` (e.g. ``"256x192"``) into ``(height, width)``.

    Sizes are written width-first on the command line everywhere in rtdepth; in code they are (H, W).
    """
    parts = text.lower().replace("×", "x").split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ValueError(f"size {text!r} is not of the form WIDTHxHEIGHT, e.g. 256x192")
    w, h = (int(p) for p in parts)
    if w <= 0 or h <= 0:
        raise ValueError(f"size {text!r} must have positive width and height")
    return h, w


class OptionError(ValueError):
    """A bad option value. The message is a template whose ``{fields}`` name options: ``str(err)`` uses the
    parameter names (``fx``), :meth:`with_names` lets the CLI put its flags instead (``--fx``) and the service
    its query parameters."""

    def __init__(self, template: str, *values: Any) -> None:
        self.template, self.values = template, values
        super().__init__(self.with_names(lambda name: name))

    def with_names(self, name: Callable[[str], str]) -> str:
        fields = {f for _, f, _, _ in string.Formatter().parse(self.template) if f}
        text = self.template.format(**{f: name(f) for f in fields})
        return text % self.values if self.values else text


def check_finite(name: str, value: Any) -> float:
    """``value`` as a float, or :class:`OptionError` naming ``name`` when it is not a finite number (NaN and
    ±inf pass every ``> 0`` check, so every numeric option goes through this first)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise OptionError("{%s} must be a number, got %r" % (name, "%s"), value) from None
    if not math.isfinite(number):
        raise OptionError("{%s} must be a finite number, got %s" % (name, "%s"), value)
    return number


class Registry(Generic[T]):
    """An ordered table ``name → record``: a layer's extension point (degradation kinds, agent tools).

    ``add`` appends (a name registered twice with another record is refused), ``remove`` drops,
    ``registered(record)`` is a ``with`` block that registers only inside it; ``get`` names the valid
    choices when a name is unknown. Records carry their own ``name``."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._items: dict[str, T] = {}

    def add(self, record: T) -> T:
        name = record.name  # type: ignore[attr-defined]
        if name in self._items and self._items[name] is not record:
            raise ValueError(f"{self.what} {name!r} registered twice")
        self._items[name] = record
        return record

    def remove(self, name: str) -> None:
        self._items.pop(name, None)

    @contextmanager
    def registered(self, record: T) -> Iterator[T]:
        self.add(record)
        try:
            yield record
        finally:
            self.remove(record.name)  # type: ignore[attr-defined]

    def names(self) -> tuple[str, ...]:
        return tuple(self._items)

    def records(self) -> tuple[T, ...]:
        return tuple(self._items.values())

    def get(self, name: str) -> T:
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise ValueError(f"unknown {self.what} {name!r}; choose one of {list(self._items)}") from None
