"""KITTI depth (Eigen split) in the BTS / Monocular-Depth-Estimation-Toolbox convention.

A split file has one sample a line: ``image_path depth_path [focal]``, e.g.::

    2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png \
        2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_02/0000000069.png 721.5377

``image_path`` is relative to ``data_path`` (the raw data), ``depth_path`` to ``gt_path`` (the annotated
depth); both default to ``root``. ``depth_path = None`` marks a frame without ground truth (45 of the 697
Eigen test lines). Depth: uint16 PNG, metres = value / 256, 0 = invalid.

Finding the split file: ``split_file=`` (relative to ``root`` or the working directory); ``root`` itself
a ``.txt``; ``split="test"`` → ``ROOT/test.txt``, ``ROOT/eigen_test_files_with_gt.txt``,
``ROOT/eigen_test_files.txt`` or ``ROOT/kitti_eigen_test.txt``; ``split=None`` → the only ``.txt`` in root.

Intrinsics: ``P_rect_02`` (``P_rect_03`` for ``image_03``) of the ``calib_cam_to_cam.txt`` found in the
image's folder or up to five folders above it (KITTI raw keeps it in the date folder), K = P[:, :3]
(``meta["K_source"] = "calib"``); else fx = fy = focal column, (cx, cy) = image centre ((W−1)/2, (H−1)/2)
(``"focal"``); else no K (``"none"``).

``kb_crop=True``: the KB crop of BTS, ``top = H − 352``, ``left = (W − 1216) // 2``, 352×1216, applied to
image, depth and K.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..io import DataError
from .common import (
    PathLike,
    RGBDDataset,
    Transform,
    crop_arrays,
    find_list_file,
    listed_name,
    load_rgbd,
    option_file,
    parse_float,
    pinhole,
    read_list_file,
    resolve_listed_path,
    resolve_option_path,
)

log = logging.getLogger(__name__)

SPLIT_PATTERNS = (
    "{split}.txt", "eigen_{split}_files_with_gt.txt", "eigen_{split}_files.txt", "kitti_eigen_{split}.txt"
)
KB_CROP_HW = (352, 1216)
CALIB_NAME = "calib_cam_to_cam.txt"
_CAMERA_RE = re.compile(r"image_0([0-3])")
_DRIVE_RE = re.compile(r"\d{4}_\d{2}_\d{2}_drive_\d{4}_sync")


@dataclass(frozen=True)
class KittiItem:
    name: str
    image: str
    depth: str | None
    focal: float | None
    camera: int


class KittiDataset(RGBDDataset):
    """KITTI from an Eigen-style split file; see the module docstring for the layout and options."""

    dataset_name = "kitti"

    def __init__(
        self,
        root: PathLike,
        split: str | None = None,
        *,
        split_file: PathLike | None = None,
        data_path: PathLike | None = None,
        gt_path: PathLike | None = None,
        require_depth: bool = True,
        kb_crop: bool = False,
        depth_scale: float = 256.0,
        min_depth: float = 1e-3,
        max_depth: float = 80.0,
        transform: Transform | None = None,
    ) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=depth_scale)
        root = Path(root)
        if root.is_file():
            base, found = root.parent, root
        elif root.is_dir():
            base, found = root, None
        else:
            raise DataError(f"{root}: KITTI root (folder or split file) not found")
        self.root = base
        self.split_file = self._find_split_file(base, split, split_file, found)
        self.data_path = resolve_option_path(base, data_path) if data_path is not None else base
        self.gt_path = resolve_option_path(base, gt_path) if gt_path is not None else base
        self.kb_crop = bool(kb_crop)
        self.require_depth = bool(require_depth)
        self._calib_cache: dict[Path, Path | None] = {}
        self._k_cache: dict[tuple[Path, int], np.ndarray] = {}
        self.items, self.num_without_depth = self._index()
        if self.require_depth and self.num_without_depth:
            log.info("%s: skipped %d lines without ground truth", self.split_file, self.num_without_depth)

    @staticmethod
    def _find_split_file(base: Path, split: str | None, split_file: PathLike | None, found: Path | None) -> Path:
        if split_file is not None:
            return option_file(base, split_file, "KITTI split file")
        if found is not None:
            return found
        if split is not None:
            return find_list_file(base, split, SPLIT_PATTERNS)
        txts = sorted(base.glob("*.txt"))
        if len(txts) == 1:
            return txts[0]
        if not txts:
            raise DataError(f"{base}: no KITTI split file (.txt) here; pass split= or split_file=")
        raise DataError(f"{base}: several split files {[p.name for p in txts]}; pass split= or split_file=")

    def _index(self) -> tuple[list[KittiItem], int]:
        items, without = [], 0
        for number, fields in read_list_file(self.split_file, min_fields=2, max_fields=3, what="KITTI split file"):
            image_text, depth_text = fields[0], fields[1]
            focal = parse_float(fields[2], self.split_file, number, "focal") if len(fields) == 3 else None
            if focal is not None and not focal > 0:
                raise DataError(f"{self.split_file}:{number}: focal must be > 0, got {focal}")
            has_depth = depth_text.lower() != "none"
            if not has_depth:
                without += 1
                if self.require_depth:
                    continue
            match = _CAMERA_RE.search(image_text)
            items.append(
                KittiItem(
                    name=listed_name(image_text),
                    image=resolve_listed_path(self.data_path, image_text),
                    depth=resolve_listed_path(self.gt_path, depth_text) if has_depth else None,
                    focal=focal,
                    camera=int(match.group(1)) if match else 2,
                )
            )
        return items, without

    # -- intrinsics -------------------------------------------------------------------------------
    def _calib_file(self, image: str) -> Path | None:
        folder = Path(image).parent
        if folder not in self._calib_cache:
            found = None
            for candidate in [folder, *list(folder.parents)[:5]]:
                if (candidate / CALIB_NAME).is_file():
                    found = candidate / CALIB_NAME
                    break
            self._calib_cache[folder] = found
        return self._calib_cache[folder]

    def _calib_K(self, calib: Path, camera: int) -> np.ndarray:
        key = (calib, camera)
        if key not in self._k_cache:
            self._k_cache[key] = read_calib_cam_to_cam(calib, camera)
        return self._k_cache[key]

    def intrinsics(self, item: KittiItem, height: int, width: int) -> tuple[np.ndarray | None, str]:
        """``(K, K_source)`` at full resolution: calibration file, else focal column, else none."""
        calib = self._calib_file(item.image)
        if calib is not None:
            return self._calib_K(calib, item.camera), "calib"
        if item.focal is not None:
            return pinhole(item.focal, item.focal, (width - 1) / 2.0, (height - 1) / 2.0), "focal"
        return None, "none"

    # -- items ------------------------------------------------------------------------------------
    def load(self, item: KittiItem) -> dict[str, Any]:
        rgb, depth = load_rgbd(item.image, item.depth, self.depth_scale)
        H, W = rgb.shape[:2]
        K, source = self.intrinsics(item, H, W)
        meta: dict[str, Any] = {"depth_scale": self.depth_scale, "has_depth": item.depth is not None,
                                "K_source": source, "camera": f"image_0{item.camera}", "kb_crop": self.kb_crop}
        if self.kb_crop:
            ch, cw = KB_CROP_HW
            if H < ch or W < cw:
                raise DataError(f"{item.image}: image is {W}x{H}, smaller than the KB crop {cw}x{ch}")
            rgb, depth, _, K = crop_arrays((H - ch, (W - cw) // 2, ch, cw), rgb, depth, None, K)
        return self.make(rgb, depth, item.name, meta=meta, K=K)

    def sequence_key(self, index: int) -> tuple[str, int] | None:
        item = self.items[index]
        drive = _DRIVE_RE.search(item.name)
        stem = Path(item.name).name
        if drive is None or not stem.isdigit():
            return None
        return f"{drive.group(0)}/image_0{item.camera}", int(stem)


def read_calib_cam_to_cam(path: PathLike, camera: int = 2) -> np.ndarray:
    """K = the left 3×3 of ``P_rect_0{camera}`` (3×4, row-major) in a KITTI ``calib_cam_to_cam.txt``."""
    path = Path(path)
    key = f"P_rect_0{camera}"
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.startswith(key + ":"):
            values = [parse_float(v, path, number, key) for v in line.split(":", 1)[1].split()]
            if len(values) != 12:
                raise DataError(f"{path}:{number}: {key} must have 12 values, got {len(values)}")
            return np.asarray(values, dtype=np.float64).reshape(3, 4)[:, :3].copy()
    raise DataError(f"{path}: no {key} line")
