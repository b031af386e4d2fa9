"""NYU Depth v2, in its two common forms.

**sync layout** (BTS's extracted training data and the official 654 test frames)::

    ROOT/<scene>/rgb_00045.jpg   ROOT/<scene>/sync_depth_00045.png   (uint16, metres = value / 1000)

Pairs are found recursively under root, or listed by a split file of ``rgb_path depth_path [focal]``
lines relative to ``data_path`` (default root; a leading ``/`` is ignored, as in BTS): ``split_file=``, or
``split="test"`` → ``ROOT/test.txt``, ``ROOT/nyudepthv2_test_files_with_gt.txt`` or ``ROOT/nyu_test.txt``,
else the pairs under ``ROOT/test/``.

**labelled .mat** (``nyu_depth_v2_labeled.mat``, 1449 frames, see ``nyu_mat``): root is the file or a
folder holding it, or ``mat_file=``. ``split="train"|"test"`` takes the indices of ``splits.mat`` beside it
(or ``splits_file=``); ``indices=`` (0-based) picks frames directly. ``labels`` + ``instances`` become the
``instances`` map (one id per object, ``meta["instance_classes"]`` names their classes).

Intrinsics (640×480): fx = 518.8579, fy = 519.4696, cx = 325.5825, cy = 253.7362; images of another size
get no K (``meta["K_source"] = "none"``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..io import DataError
from .common import (
    PathLike,
    RGBDDataset,
    Transform,
    check_root,
    first_list_file,
    listed_name,
    load_rgbd,
    option_file,
    parse_float,
    pinhole,
    read_list_file,
    resolve_listed_path,
    resolve_option_path,
)
from .nyu_mat import LabeledMat, object_ids, read_split_indices

NYU_K = pinhole(518.8579, 519.4696, 325.5825, 253.7362)
NYU_SIZE = (480, 640)
MAT_NAME = "nyu_depth_v2_labeled.mat"
SPLIT_PATTERNS = ("{split}.txt", "nyudepthv2_{split}_files_with_gt.txt", "nyu_{split}.txt")
_RGB_RE = re.compile(r"rgb_(\d+)\.(?:jpg|jpeg|png)$", re.IGNORECASE)


@dataclass(frozen=True)
class SyncItem:
    name: str
    rgb: PathLike
    depth: PathLike


class NyuDataset(RGBDDataset):
    """NYU Depth v2 from the sync layout or the labelled .mat; see the module docstring."""

    dataset_name = "nyu"

    def __init__(
        self,
        root: PathLike,
        split: str | None = None,
        *,
        layout: str = "auto",
        split_file: PathLike | None = None,
        data_path: PathLike | None = None,
        mat_file: PathLike | None = None,
        splits_file: PathLike | None = None,
        indices: Sequence[int] | None = None,
        depth_scale: float = 1000.0,
        min_depth: float = 1e-3,
        max_depth: float = 10.0,
        transform: Transform | None = None,
    ) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=depth_scale)
        self.root = check_root(root, "NYU root", folder=False)
        if layout not in ("auto", "sync", "mat"):
            raise ValueError(f"layout must be 'auto', 'sync' or 'mat', got {layout!r}")
        self.split = split
        mat = self._find_mat(mat_file) if layout != "sync" else None
        if layout == "mat" and mat is None:
            raise DataError(f"{self.root}: no {MAT_NAME} (pass mat_file=)")
        self.layout = "mat" if mat is not None else "sync"
        self.mat: LabeledMat | None = None
        if mat is not None:
            self.mat = LabeledMat(mat)
            self.items = self._mat_indices(split, splits_file, indices)
        else:
            if indices is not None:
                raise ValueError("indices= selects frames of the labelled .mat; the sync layout uses split files")
            self.items = self._sync_index(split, split_file, data_path)

    # -- sync layout ------------------------------------------------------------------------------
    def _sync_index(self, split: str | None, split_file: PathLike | None, data_path: PathLike | None) -> list[SyncItem]:
        if not self.root.is_dir():
            raise DataError(f"{self.root}: NYU sync root must be a folder")
        base = resolve_option_path(self.root, data_path) if data_path is not None else self.root
        if split_file is not None:
            return self._listed(option_file(self.root, split_file, "NYU split file"), base)
        if split is not None:
            path = first_list_file(self.root, split, SPLIT_PATTERNS)
            if path is not None:
                return self._listed(path, base)
            if (self.root / split).is_dir():
                return _discover_pairs(self.root / split, prefix=f"{split}/")
            tried = ", ".join(p.format(split=split) for p in SPLIT_PATTERNS)
            raise DataError(f"{self.root}: no NYU split file for split {split!r} ({tried}) and no folder {split}/")
        return _discover_pairs(self.root)

    def _listed(self, path: Path, base: Path) -> list[SyncItem]:
        items = []
        for number, fields in read_list_file(path, min_fields=2, max_fields=3, what="NYU split file"):
            if len(fields) == 3:
                parse_float(fields[2], path, number, "focal")
            items.append(SyncItem(listed_name(fields[0]), resolve_listed_path(base, fields[0]),
                                  resolve_listed_path(base, fields[1])))
        return items

    # -- labelled .mat ----------------------------------------------------------------------------
    def _find_mat(self, mat_file: PathLike | None) -> Path | None:
        if mat_file is not None:
            base = self.root if self.root.is_dir() else self.root.parent
            return resolve_option_path(base, mat_file)
        if self.root.is_file() and self.root.suffix.lower() == ".mat":
            return self.root
        if (self.root / MAT_NAME).is_file():
            return self.root / MAT_NAME
        return None

    def _mat_indices(self, split: str | None, splits_file: PathLike | None, indices: Sequence[int] | None) -> list[int]:
        assert self.mat is not None
        n = self.mat.size
        if indices is not None:
            out = [int(i) for i in indices]
            bad = [i for i in out if not 0 <= i < n]
            if bad:
                raise ValueError(f"indices must lie in 0..{n - 1} for {self.mat.path}, got {bad[:5]}")
            return out
        if split is None:
            return list(range(n))
        folder = self.mat.path.parent
        path = resolve_option_path(folder, splits_file) if splits_file is not None else folder / "splits.mat"
        return read_split_indices(path, split, n)

    # -- items ------------------------------------------------------------------------------------
    def load(self, item: SyncItem | int) -> dict[str, Any]:
        meta: dict[str, Any] = {"layout": self.layout}
        instances = None
        if isinstance(item, SyncItem):
            rgb, depth = load_rgbd(item.rgb, item.depth, self.depth_scale)
            name, meta["depth_scale"] = item.name, self.depth_scale
        else:  # the .mat holds metres: no depth scale
            assert self.mat is not None
            rgb, depth, labels, inst = self.mat.frame(item)
            name, meta["index"] = f"labeled_{item:05d}", item
            if labels is not None or inst is not None:
                instances, classes = object_ids(labels, inst)
                names = self.mat.names
                meta["instance_classes"] = {
                    k: (names[c - 1] if 0 < c <= len(names) else str(c)) for k, c in classes.items()
                }
        K = NYU_K if rgb.shape[:2] == NYU_SIZE else None
        meta["K_source"] = "nyu_default" if K is not None else "none"
        return self.make(rgb, depth, name, meta=meta, instances=instances, K=K)


def _discover_pairs(folder: Path, prefix: str = "") -> list[SyncItem]:
    """Every ``rgb_N.jpg`` under ``folder`` whose ``sync_depth_N.png`` sits beside it, sorted by path."""
    items = []
    for rgb in sorted(folder.rglob("rgb_*")):
        match = _RGB_RE.fullmatch(rgb.name)
        if match is None:
            continue
        depth = rgb.parent / f"sync_depth_{match.group(1)}.png"
        if depth.is_file():
            name = prefix + rgb.relative_to(folder).with_suffix("").as_posix()
            items.append(SyncItem(name, rgb, depth))
    if not items:
        raise DataError(f"{folder}: no NYU pairs rgb_N.jpg + sync_depth_N.png found")
    return items
