"""Base (clean) frames for training and evaluating the front-end: synthetic folders and real 7-Scenes.

A *frame set* is a small in-memory stack at the working resolution: ``images`` uint8 ``[N,H,W,3]``, ``depth``
float32 ``[N,H,W]`` (metres, 0 invalid), and for sequences ``K`` ``[N,3,3]`` and ``pose`` ``[N,4,4]``.
Real frames are resized with area interpolation (depth with nearest), intrinsics scaled to match.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ..data.io import DataError, read_rgb

#: the working resolution of the front-end, (H, W)
WORK_SIZE = (192, 256)


@dataclass
class FrameSet:
    images: np.ndarray
    depth: np.ndarray
    K: np.ndarray | None = None
    pose: np.ndarray | None = None
    names: list[str] = field(default_factory=list)
    source: str = ""

    def __len__(self) -> int:
        return len(self.images)

    @staticmethod
    def concat(sets: Sequence["FrameSet"], source: str = "") -> "FrameSet":
        return FrameSet(np.concatenate([s.images for s in sets]), np.concatenate([s.depth for s in sets]),
                        names=[n for s in sets for n in s.names], source=source or "+".join(s.source for s in sets))


def resize_frame(image: np.ndarray, depth: np.ndarray | None, size: tuple[int, int] = WORK_SIZE
                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """Resize to ``size`` = (H, W): area interpolation for RGB, nearest for depth."""
    h, w = size
    if image.shape[:2] != (h, w):
        image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    if depth is not None and depth.shape != (h, w):
        depth = cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST)
    return image, depth


def load_folder_frames(root: str | Path, split: str | None = None, limit: int | None = None) -> FrameSet:
    """Frames of a folder dataset (what ``rtdepth synth`` writes), at the working size."""
    from ..data import load_dataset

    ds = load_dataset("folder", str(root), split=split)
    n = len(ds) if limit is None else min(limit, len(ds))
    imgs, deps, Ks, poses, names = [], [], [], [], []
    for i in range(n):
        s = ds[i]
        img = (s["image"].numpy().transpose(1, 2, 0) * 255 + 0.5).astype(np.uint8)
        img, d = resize_frame(img, s["depth"].numpy()[0])
        imgs.append(img)
        deps.append(d)
        Ks.append(s["K"].numpy() if "K" in s else np.eye(3, dtype=np.float32))
        poses.append(s["pose"].numpy() if "pose" in s else np.eye(4, dtype=np.float32))
        names.append(s["meta"]["name"])
    return FrameSet(np.stack(imgs), np.stack(deps), np.stack(Ks), np.stack(poses), names, source=str(root))


def load_7scenes_frames(root: str | Path, indices: Sequence[int]) -> FrameSet:
    """Microsoft 7-Scenes frames ``frame-NNNNNN.{color.jpg,depth.png,pose.txt}`` (depth mm, 0/65535 invalid;
    fx = fy = 585 at 640×480 unless ``camera-intrinsics.txt`` says otherwise), at the working size."""
    root = Path(root)
    k_file = root / "camera-intrinsics.txt"
    K0 = np.loadtxt(k_file) if k_file.is_file() else np.array([[585.0, 0, 320], [0, 585.0, 240], [0, 0, 1]])
    imgs, deps, Ks, poses, names = [], [], [], [], []
    for i in indices:
        stem = root / f"frame-{i:06d}"
        rgb = read_rgb(f"{stem}.color.jpg")
        raw = cv2.imread(f"{stem}.depth.png", cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise DataError(f"{stem}.depth.png: cannot read depth")
        depth = raw.astype(np.float32) / 1000.0
        depth[raw == 65535] = 0
        h0, w0 = rgb.shape[:2]
        img, d = resize_frame(rgb, depth)
        sx, sy = WORK_SIZE[1] / w0, WORK_SIZE[0] / h0
        K = K0.copy()
        K[0] *= sx
        K[1] *= sy
        imgs.append(img)
        deps.append(d)
        Ks.append(K.astype(np.float32))
        pose_file = Path(f"{stem}.pose.txt")
        poses.append(np.loadtxt(pose_file).astype(np.float32) if pose_file.is_file() else np.eye(4, dtype=np.float32))
        names.append(stem.name)
    return FrameSet(np.stack(imgs), np.stack(deps), np.stack(Ks), np.stack(poses), names, source=str(root))
