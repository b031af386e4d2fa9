"""Parts shared by the dataset readers.

- list files (split files, TUM ``rgb.txt``, associations): whitespace-separated fields, ``#`` comments;
- paths listed in those files, resolved against a base folder (the BTS convention: relative, even when
  written with a leading ``/``);
- loading an RGB image with its depth (and instances), with the pairing checks: sizes must agree;
- the base ``Dataset`` (``RGBDDataset``): an index built at construction, files read lazily per item, an
  optional ``transform``, and the ``sequences()`` / ``frames_of()`` helpers;
- pinhole intrinsics and crops that keep ``K`` consistent.
"""

from __future__ import annotations

import json
import os
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from torch.utils.data import Dataset

from ..io import DataError, read_depth_png, read_rgb, read_uint16_png
from ..sample import make_sample

PathLike = str | os.PathLike
Transform = Callable[[dict[str, Any]], dict[str, Any]]


# --------------------------------------------------------------------------------------- list files
def read_list_file(
    path: PathLike, *, min_fields: int = 1, max_fields: int | None = None, what: str = "list file"
) -> list[tuple[int, list[str]]]:
    """Parse a text file of whitespace-separated fields, one record a line.

    Blank lines and lines starting with ``#`` are skipped. Returns ``(line_number, fields)`` pairs
    (1-based line numbers, for error messages). A line with too few or too many fields is a ``DataError``
    naming the file and the line.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: {what} not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: {what} is not UTF-8 text ({exc})") from exc
    records: list[tuple[int, list[str]]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split()
        if len(fields) < min_fields or (max_fields is not None and len(fields) > max_fields):
            want = f"{min_fields}" if max_fields == min_fields else f"{min_fields}..{max_fields or 'any'}"
            raise DataError(f"{path}:{number}: expected {want} fields, got {len(fields)}: {line!r}")
        records.append((number, fields))
    return records


def parse_float(text: str, path: PathLike, line: int, field: str) -> float:
    """``float(text)`` with a ``DataError`` naming the file, line and field when it is not a number."""
    try:
        return float(text)
    except ValueError:
        raise DataError(f"{path}:{line}: {field} {text!r} is not a number") from None


def first_list_file(folder: Path, split: str, patterns: Sequence[str]) -> Path | None:
    """The first ``folder / pattern.format(split=split)`` that is a file, or ``None``."""
    for pattern in patterns:
        path = folder / pattern.format(split=split)
        if path.is_file():
            return path
    return None


def find_list_file(folder: Path, split: str, patterns: Sequence[str], what: str = "split file") -> Path:
    """The first ``folder / pattern.format(split=split)`` that exists, else a ``DataError`` listing them."""
    path = first_list_file(folder, split, patterns)
    if path is not None:
        return path
    names = ", ".join(p.format(split=split) for p in patterns)
    raise DataError(f"{folder}: no {what} for split {split!r} (looked for {names})")


def resolve_listed_path(base: PathLike, text: str) -> str:
    """A path from a list file: relative to ``base`` (a leading ``/`` is ignored, as in BTS's
    ``data_path + "./" + path``), unless it is absolute and does not exist under ``base``.

    Returned as a string: split files run to tens of thousands of lines, and ``pathlib`` would dominate
    the index build."""
    if os.path.isabs(text):
        under = os.path.join(base, text.lstrip("/\\"))
        return under if os.path.exists(under) else text
    return os.path.join(base, text)


def resolve_option_path(base: Path, value: PathLike) -> Path:
    """An option path (``split_file``, ``data_path``…): absolute as given, relative to ``base`` when it
    exists there, else relative to the working directory."""
    path = Path(value)
    if path.is_absolute():
        return path
    return base / path if (base / path).exists() else path


def option_file(base: Path, value: PathLike, what: str) -> Path:
    """:func:`resolve_option_path` for an option naming a file that must exist (``DataError`` naming it)."""
    path = resolve_option_path(base, value)
    if not path.is_file():
        raise DataError(f"{path}: {what} not found")
    return path


def listed_name(text: str) -> str:
    """The sample name of a path listed in a split file: without extension and leading ``/``, with ``/``
    separators (``"/a/b/0001.png"`` → ``"a/b/0001"``)."""
    return os.path.splitext(text.lstrip("/"))[0].replace(os.sep, "/")


def check_root(root: PathLike, what: str, *, folder: bool = True) -> Path:
    """``Path(root)``, which must be a folder (``folder=True``) or at least exist; else ``DataError``."""
    path = Path(root)
    if not (path.is_dir() if folder else path.exists()):
        raise DataError(f"{path}: {what} not found")
    return path


def read_json(path: PathLike, what: str = "JSON file") -> Any:
    """Load a JSON file; missing or malformed files raise ``DataError`` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: {what} not found")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: malformed {what} ({exc})") from exc


def as_matrix(value: Any, shape: tuple[int, int], path: PathLike, field: str) -> np.ndarray:
    """``value`` (nested lists) as a finite float64 array of ``shape``, else ``DataError`` naming the field."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DataError(f"{path}: field {field!r} is not a numeric matrix") from None
    if arr.shape != shape:
        raise DataError(f"{path}: field {field!r} must be {shape[0]}x{shape[1]}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise DataError(f"{path}: field {field!r} contains NaN or inf")
    return arr


# --------------------------------------------------------------------------------------- pixels
def check_same_size(rgb: np.ndarray, rgb_path: PathLike, other: np.ndarray, other_path: PathLike, what: str) -> None:
    """Raise ``DataError`` naming both files when ``other`` is not the size of the RGB image."""
    if other.shape[:2] != rgb.shape[:2]:
        (h, w), (oh, ow) = rgb.shape[:2], other.shape[:2]
        raise DataError(f"{other_path}: {what} is {ow}x{oh} but its image {rgb_path} is {w}x{h} (WxH)")


def load_rgbd(rgb_path: PathLike, depth_path: PathLike | None, depth_scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Read an RGB image (uint8 ``[H,W,3]``) and its uint16 depth PNG as metres (value / ``depth_scale``).

    ``depth_path=None`` means no ground truth: an all-invalid (zero) depth of the image's size.
    """
    rgb = read_rgb(rgb_path)
    if depth_path is None:
        return rgb, np.zeros(rgb.shape[:2], dtype=np.float32)
    depth = read_depth_png(depth_path, depth_scale)
    check_same_size(rgb, rgb_path, depth, depth_path, "depth")
    return rgb, depth


def load_instances(path: PathLike, rgb: np.ndarray, rgb_path: PathLike) -> np.ndarray:
    """Read a uint16 instance-id PNG (0 = background) as int32, checked against the image's size."""
    ids = read_uint16_png(path, what="instances")
    check_same_size(rgb, rgb_path, ids, path, "instances")
    return ids.astype(np.int32)


def pinhole(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The intrinsic matrix ``[[fx,0,cx],[0,fy,cy],[0,0,1]]`` (float64)."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def crop_arrays(
    box: tuple[int, int, int, int],
    image: np.ndarray,
    depth: np.ndarray,
    instances: np.ndarray | None = None,
    K: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Crop ``box = (top, left, height, width)`` from image, depth and instances; shift the principal
    point: ``cx' = cx − left``, ``cy' = cy − top`` (focal lengths unchanged)."""
    top, left, h, w = box
    sl = (slice(top, top + h), slice(left, left + w))
    image, depth = image[sl], depth[sl]
    if instances is not None:
        instances = instances[sl]
    if K is not None:
        K = np.array(K, dtype=np.float64, copy=True)
        K[0, 2] -= left
        K[1, 2] -= top
    return image, depth, instances, K


# --------------------------------------------------------------------------------------- base dataset
class RGBDDataset(Dataset, ABC):
    """Base of every reader: ``items`` (the index) is built in ``__init__``; ``load(item)`` reads one sample.

    Subclasses set ``dataset_name``, ``min_depth``, ``max_depth`` and ``items``, implement ``load``, and may
    override ``sequence_key`` (``(sequence, frame)`` of an item) to enable ``sequences``/``frames_of``.
    ``depth_scale`` (depth PNG value per metre), when given, is checked positive and kept as ``self.depth_scale``.
    """

    dataset_name: str = "rgbd"

    def __init__(self, *, transform: Transform | None = None, min_depth: float, max_depth: float,
                 depth_scale: float | None = None) -> None:
        if transform is not None and not callable(transform):
            raise TypeError(f"transform must be callable on a sample dict, got {type(transform).__name__}")
        check_depth_range(min_depth, max_depth)
        self.transform = transform
        self.min_depth = float(min_depth)
        self.max_depth = float(max_depth)
        if depth_scale is not None:
            self.depth_scale = check_positive(depth_scale, "depth_scale")
        self.items: list[Any] = []
        self._sequence_table: dict[str, list[int]] | None = None

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict[str, Any]:
        n = len(self.items)
        if not -n <= index < n:
            raise IndexError(f"{type(self).__name__} index {index} out of range for {n} samples")
        sample = self.load(self.items[index])
        return self.transform(sample) if self.transform is not None else sample

    @abstractmethod
    def load(self, item: Any) -> dict[str, Any]:
        """Read the files of one index entry and return a contract sample."""

    def make(self, image: np.ndarray, depth: np.ndarray, name: str, **kwargs: Any) -> dict[str, Any]:
        """``make_sample`` with this reader's base meta (``dataset``, ``name``, depth range) plus ``meta=``."""
        meta = {"dataset": self.dataset_name, "name": name, "min_depth": self.min_depth, "max_depth": self.max_depth}
        meta.update(kwargs.pop("meta", {}))
        return make_sample(image, depth, meta, **kwargs)

    # -- sequences --------------------------------------------------------------------------------
    def sequence_key(self, index: int) -> tuple[str, int] | None:
        """``(sequence, frame)`` of item ``index``, or ``None`` when the reader knows no sequences."""
        return None

    def sequences(self) -> list[str]:
        """Names of the sequences in this dataset (sorted); empty when the reader has none."""
        return sorted(self._sequences())

    def frames_of(self, sequence: str) -> list[int]:
        """Dataset indices of ``sequence``'s samples, in frame order."""
        table = self._sequences()
        if sequence not in table:
            raise KeyError(f"unknown sequence {sequence!r}; this dataset has {sorted(table)[:10]}")
        return list(table[sequence])

    def _sequences(self) -> dict[str, list[int]]:
        if self._sequence_table is None:
            grouped: dict[str, list[tuple[int, int]]] = {}
            for i in range(len(self.items)):
                key = self.sequence_key(i)
                if key is not None:
                    grouped.setdefault(key[0], []).append((key[1], i))
            self._sequence_table = {s: [i for _, i in sorted(v)] for s, v in grouped.items()}
        return self._sequence_table


def check_depth_range(min_depth: float, max_depth: float) -> None:
    """Raise ``ValueError`` unless ``0 <= min_depth < max_depth`` (finite)."""
    if not (np.isfinite(min_depth) and np.isfinite(max_depth) and 0 <= min_depth < max_depth):
        raise ValueError(f"depth range must satisfy 0 <= min_depth < max_depth, got {min_depth}, {max_depth}")


def check_positive(value: float, name: str) -> float:
    """Return ``float(value)`` if finite and > 0, else ``ValueError`` naming the option."""
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value}")
    return value


def unique_in_order(values: Iterable[str]) -> list[str]:
    """``values`` without repeats, first occurrence kept."""
    return list(dict.fromkeys(values))
