"""Batch plumbing shared by ``rtdepth degrade|assess|restore``: collect images, read each, run a function,
time it, skip bad items with a reason and count everything."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..data.io import DataError, read_depth_png, read_rgb, write_rgb


class OutputWriteError(Exception):
    """An output could not be written: the destination is the problem, not the image, so the batch stops
    (:func:`run_batch` lets it through) and the command reports it once; the message names the path."""


def write_image(path: Path, rgb: np.ndarray) -> None:
    """:func:`~rtdepth.data.io.write_rgb`, with a failed write raised as :class:`OutputWriteError`."""
    try:
        write_rgb(path, rgb)
    except OSError as err:
        raise OutputWriteError(f"{path}: cannot write ({(err.strerror or str(err)).lower()})") from None


@dataclass(frozen=True)
class ImageItem:
    path: Path
    name: str                         # output stem (sub-folders kept)
    depth_path: Path | None = None    # depth of a folder-layout dataset, for haze
    depth_scale: float | None = None


@dataclass
class BatchResult:
    processed: int = 0
    failed: int = 0
    skipped: list[str] = field(default_factory=list)   # inputs that are not images, with the reason
    errors: list[str] = field(default_factory=list)    # images that failed, with the reason
    ms: list[float] = field(default_factory=list)      # per processed image
    records: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        ms = np.asarray(self.ms) if self.ms else np.zeros(1)
        return {"processed": self.processed, "failed": self.failed, "skipped": len(self.skipped),
                "ms_median": round(float(np.median(ms)), 3), "ms_max": round(float(ms.max()), 3)}


def collect_images(inputs: Sequence[str | os.PathLike]) -> tuple[list[ImageItem], list[str]]:
    """Images and images found recursively in folders (videos are refused with a reason). A folder of the
    ``rtdepth synth`` layout (``dataset.json`` + ``rgb/`` + ``depth/``) lends each image its depth PNG."""
    from ..engine.predict import collect_sources

    sources, skipped = collect_sources(inputs)
    items: list[ImageItem] = []
    for s in sources:
        if s.kind != "image":
            skipped.append(f"{s.path}: videos are not supported here; extract frames first")
            continue
        depth_path, scale = _dataset_depth(s.path)
        items.append(ImageItem(s.path, s.name, depth_path, scale))
    return items, skipped


def _dataset_depth(path: Path) -> tuple[Path | None, float | None]:
    if path.parent.name != "rgb":
        return None, None
    root = path.parent.parent
    info, depth = root / "dataset.json", root / "depth" / f"{path.stem}.png"
    if not (info.is_file() and depth.is_file()):
        return None, None
    try:
        return depth, float(json.loads(info.read_text())["depth_scale"])
    except (ValueError, KeyError, TypeError):
        return None, None


def read_item(item: ImageItem) -> tuple[np.ndarray, np.ndarray | None]:
    """uint8 RGB and, when the item has one, its depth in metres at the image's size."""
    rgb = read_rgb(item.path)
    depth = None
    if item.depth_path is not None and item.depth_scale is not None:
        depth = read_depth_png(item.depth_path, item.depth_scale)
        if depth.shape != rgb.shape[:2]:
            raise DataError(f"{item.depth_path}: depth {list(depth.shape)} does not match image "
                            f"{list(rgb.shape[:2])}")
    return rgb, depth


def run_batch(items: Iterable[ImageItem], fn: Callable[[ImageItem, np.ndarray, np.ndarray | None], dict[str, Any]],
              result: BatchResult, progress: Any = None, task: Any = None) -> BatchResult:
    """Run ``fn(item, rgb_uint8, depth)`` on each item; a read or processing error counts as failed."""
    for item in items:
        try:
            rgb, depth = read_item(item)
            t0 = time.perf_counter()
            record = fn(item, rgb, depth)
            ms = (time.perf_counter() - t0) * 1e3
            result.processed += 1
            result.ms.append(ms)
            result.records.append({"name": item.name, "input": str(item.path), "ms": round(ms, 3), **record})
        except (DataError, ValueError, OSError) as err:
            result.failed += 1
            result.errors.append(f"{item.path}: {err}" if str(item.path) not in str(err) else str(err))
        if progress is not None:
            progress.advance(task)
    return result
