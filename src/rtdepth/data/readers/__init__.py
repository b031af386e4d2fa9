"""Dataset readers: ``load_dataset(kind, root, split=None, **options)`` → a ``torch.utils.data.Dataset``.

Each kind lives in its own module (``folder``, ``kitti``, ``nyu``, ``diml``, ``tum``, ``sevenscenes``, ``frames``) and
exposes a Dataset class whose items follow the sample contract (``rtdepth.data.sample``). :func:`resolve_split`
(``splits``) is the one rule for which split a command opens (``''`` = all; no split structure = all, with
a notice).
"""

from __future__ import annotations

import importlib
import os
from typing import Any

from torch.utils.data import Dataset

from .splits import has_split_structure, resolve_split

# kind -> "module:ClassName"
DATASET_KINDS: dict[str, str] = {
    "folder": "folder:FolderDataset",
    "kitti": "kitti:KittiDataset",
    "nyu": "nyu:NyuDataset",
    "diml": "diml:DimlDataset",
    "tum": "tum:TumDataset",
    "7scenes": "sevenscenes:SevenScenesDataset",
    "frames": "frames:FramesDataset",
}


def load_dataset(kind: str, root: str, split: str | None = None, **options: Any) -> Dataset:
    """Open the dataset of ``kind`` at ``root`` (optionally a named ``split``) with reader ``options``."""
    if kind not in DATASET_KINDS:
        raise ValueError(f"unknown dataset kind {kind!r}; choose one of {sorted(DATASET_KINDS)}")
    module_name, cls_name = DATASET_KINDS[kind].split(":")
    module = importlib.import_module(f"{__name__}.{module_name}")
    return getattr(module, cls_name)(root, split=split, **options)


def parse_data_spec(spec: str) -> tuple[str, str]:
    """Split a command-line ``KIND:ROOT`` into ``(kind, root)``; a bare path means ``folder``.

    A ``WORD:REST`` whose word is not a known kind is an error naming the valid kinds, unless the whole
    text is an existing path (a folder whose name holds a colon)."""
    if ":" in spec:
        kind, root = spec.split(":", 1)
        if kind in DATASET_KINDS:
            return kind, root
        if kind.isidentifier() and len(kind) > 1 and not os.path.exists(spec):
            raise ValueError(f"unknown dataset kind {kind!r} in {spec!r}; valid kinds: "
                             f"{', '.join(sorted(DATASET_KINDS))} (KIND:ROOT, or a bare folder path)")
    return "folder", spec


__all__ = ["DATASET_KINDS", "has_split_structure", "load_dataset", "parse_data_spec", "resolve_split"]
