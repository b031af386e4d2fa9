"""Microsoft 7-Scenes sequences (Kinect v1)::

    SEQ/frame-000000.color.png|jpg   colour, 640×480
    SEQ/frame-000000.depth.png       uint16 millimetres; 0 and 65535 are invalid
    SEQ/frame-000000.pose.txt        4×4 camera-to-world matrix (KinectFusion)
    SEQ/camera-intrinsics.txt        3×3 K (optional; default fx = fy = 585, cx = 320, cy = 240)

``root`` is a sequence folder or a folder holding one (``seq-01/``, ``data/``…; ``split=`` names it). Colour
and depth come from different sensors and are not registered in the original release (approximate per-pixel
alignment). Frames are 30 Hz: ``meta["timestamp"] = frame / 30``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from ..io import DataError, read_uint16_png
from .common import PathLike, RGBDDataset, Transform, as_matrix, check_root, pinhole

_FRAME_RE = re.compile(r"^frame-(\d+)\.color\.(png|jpg|jpeg)$")
DEFAULT_K = (585.0, 585.0, 320.0, 240.0)
FPS = 30.0


class SevenScenesDataset(RGBDDataset):
    """7-Scenes frames with depth (metres), intrinsics and ground-truth poses; see the module docstring."""

    dataset_name = "7scenes"

    def __init__(self, root: PathLike, split: str | None = None, *, min_depth: float = 1e-3, max_depth: float = 10.0,
                 transform: Transform | None = None) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=1000.0)
        self.root = check_root(root, "7-Scenes folder")
        self.seq_dir = self._sequence_dir(split)
        self.items = sorted((int(m.group(1)), p) for p in self.seq_dir.iterdir()
                            if (m := _FRAME_RE.match(p.name)))
        if not self.items:
            raise DataError(f"{self.seq_dir}: no frame-NNNNNN.color.png|jpg files (not a 7-Scenes sequence)")
        k_path = self.seq_dir / "camera-intrinsics.txt"
        if k_path.is_file():
            try:
                values = np.loadtxt(k_path, dtype=np.float64)
            except ValueError as err:
                raise DataError(f"{k_path}: not a numeric 3x3 matrix ({err})") from None
            self.K = as_matrix(values, (3, 3), k_path, "K")
        else:
            self.K = pinhole(*DEFAULT_K)

    def _sequence_dir(self, split: str | None) -> Path:
        if split is not None:
            seq = self.root / split
            if not seq.is_dir():
                raise DataError(f"{seq}: 7-Scenes sequence {split!r} not found")
            return seq
        if any(_FRAME_RE.match(p.name) for p in self.root.iterdir()):
            return self.root
        subs = sorted(p for p in self.root.iterdir() if p.is_dir() and any(_FRAME_RE.match(q.name) for q in p.iterdir()))
        if not subs:
            raise DataError(f"{self.root}: no 7-Scenes frames here nor in its sub-folders")
        return subs[0]

    def load(self, item: tuple[int, Path]) -> dict[str, Any]:
        from ..io import read_rgb

        number, color_path = item
        stem = color_path.name.split(".color.")[0]
        rgb = read_rgb(color_path)
        depth_path = color_path.with_name(f"{stem}.depth.png")
        raw = read_uint16_png(depth_path, what="depth")
        if raw.shape != rgb.shape[:2]:
            raise DataError(f"{depth_path}: depth is {raw.shape[1]}x{raw.shape[0]} but {color_path} is "
                            f"{rgb.shape[1]}x{rgb.shape[0]} (WxH)")
        depth = np.where(raw == 65535, 0, raw).astype(np.float32) / 1000.0
        pose_path = color_path.with_name(f"{stem}.pose.txt")
        pose = None
        if pose_path.is_file():
            try:
                pose = as_matrix(np.loadtxt(pose_path, dtype=np.float64), (4, 4), pose_path, "pose")
            except ValueError as err:
                raise DataError(f"{pose_path}: not a numeric 4x4 matrix ({err})") from None
        meta = {"depth_scale": 1000.0, "sequence": self.seq_dir.name, "frame": number, "timestamp": number / FPS,
                "has_pose": pose is not None}
        return self.make(rgb, depth, f"{self.seq_dir.name}/{stem}", meta=meta, K=self.K, pose=pose)

    def sequence_key(self, index: int) -> tuple[str, int] | None:
        return self.seq_dir.name, self.items[index][0]
