"""Dataset readers: ``load_dataset(kind, root, split=None, **options)`` → a ``torch.utils.data.Dataset``.

Each kind lives in its own module (``folder``, ``kitti``, ``nyu``, ``diml``, ``tum``) and exposes a
Dataset class whose items follow the sample contract (``rtdepth.data.sample``).
"""

from __future__ import annotations

import importlib
from typing import Any

from torch.utils.data import Dataset

# kind -> "module:ClassName"
DATASET_KINDS: dict[str, str] = {
    "folder": "folder:FolderDataset",
    "kitti": "kitti:KittiDataset",
    "nyu": "nyu:NyuDataset",
    "diml": "diml:DimlDataset",
    "tum": "tum:TumDataset",
    "7scenes": "sevenscenes:SevenScenesDataset",
}


def load_dataset(kind: str, root: str, split: str | None = None, **options: Any) -> Dataset:
    """Open the dataset of ``kind`` at ``root`` (optionally a named ``split``) with reader ``options``."""
    if kind not in DATASET_KINDS:
        raise ValueError(f"unknown dataset kind {kind!r}; choose one of {sorted(DATASET_KINDS)}")
    module_name, cls_name = DATASET_KINDS[kind].split(":")
    module = importlib.import_module(f"{__name__}.{module_name}")
    return getattr(module, cls_name)(root, split=split, **options)


def parse_data_spec(spec: str) -> tuple[str, str]:
    """Split a command-line ``KIND:ROOT`` into ``(kind, root)``; a bare path means ``folder``."""
    if ":" in spec:
        kind, root = spec.split(":", 1)
        if kind in DATASET_KINDS:
            return kind, root
    return "folder", spec
