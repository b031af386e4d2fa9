"""TUM RGB-D sequences::

    SEQ/rgb.txt  SEQ/depth.txt       ``timestamp path`` lines (``#`` comments)
    SEQ/groundtruth.txt              ``t tx ty tz qx qy qz qw`` (optional)
    SEQ/rgb/*.png  SEQ/depth/*.png   depth uint16, metres = value / 5000, 0 = invalid

``root`` is one sequence folder or a folder of them (``split=`` names one). RGB and depth frames are
paired by TUM's ``associate.py`` rule (greedy closest pairs with ``|Δt| < tolerance``, default 0.02 s, each
frame used once), or read from a precomputed ``associations=`` file (``t_rgb rgb t_depth depth``).

Poses are camera-to-world 4×4 at the **RGB** timestamp: by default interpolated (linear translation,
slerp rotation) between the ground-truth samples around it when both lie within ``pose_tolerance``
(default = ``tolerance``), else the nearest within it (``pose="nearest"`` always takes the nearest).
A frame with no ground truth close enough has no ``pose`` (``meta["has_pose"] = False``); pass
``require_pose=True`` to drop such frames.

Intrinsics: TUM's published values, chosen by ``camera="fr1"|"fr2"|"fr3"`` or from the folder name
(``freiburg1`` / ``fr1`` …); the lens distortion ``[k1, k2, p1, p2, k3]`` goes into ``meta["distortion"]``.
Where it is not zero (fr1, fr2) the colour image and the depth registered to it are **undistorted** onto
the pinhole ``K`` (:mod:`~rtdepth.data.readers.undistort`: colour bilinear, depth nearest) and
``meta["undistorted"] = True``; ``undistort=False`` keeps the raw images. Unknown camera: no ``K``.
"""

from __future__ import annotations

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
    check_positive,
    check_root,
    load_rgbd,
    parse_float,
    pinhole,
    read_list_file,
    resolve_listed_path,
    resolve_option_path,
)
from .trajectory import PoseTable, associate
from .undistort import Undistorter, has_distortion

#: TUM's published colour-camera calibration: (fx, fy, cx, cy), distortion (k1, k2, p1, p2, k3).
CAMERAS: dict[str, tuple[tuple[float, float, float, float], tuple[float, ...]]] = {
    "fr1": ((517.306, 516.469, 318.643, 255.313), (0.262383, -0.953104, -0.005358, 0.002628, 1.163314)),
    "fr2": ((520.9, 521.0, 325.1, 249.7), (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)),
    "fr3": ((535.4, 539.2, 320.1, 247.6), (0.0, 0.0, 0.0, 0.0, 0.0)),
}
GT_FIELDS = ("t", "tx", "ty", "tz", "qx", "qy", "qz", "qw")
_CAMERA_RE = re.compile(r"(?<![a-z0-9])(?:freiburg|fr)([123])(?![0-9])")


@dataclass(frozen=True)
class TumFrame:
    sequence: str
    frame: int
    rgb_time: str
    rgb: str
    depth_time: str
    depth: str
    pose: np.ndarray | None
    pose_source: str
    camera: str | None


def camera_from_path(path: Path) -> str | None:
    """``"fr1"``/``"fr2"``/``"fr3"`` from the nearest folder name mentioning ``freiburgN`` or ``frN``."""
    for part in reversed(path.resolve().parts):
        match = _CAMERA_RE.search(part.lower())
        if match:
            return f"fr{match.group(1)}"
    return None


def read_timestamps(path: Path) -> tuple[list[str], list[str]]:
    """``(timestamps as written, paths)`` of a TUM ``rgb.txt`` / ``depth.txt``."""
    times, paths = [], []
    for number, fields in read_list_file(path, min_fields=2, max_fields=2, what="TUM list file"):
        parse_float(fields[0], path, number, "timestamp")
        times.append(fields[0])
        paths.append(fields[1])
    return times, paths


def read_groundtruth(path: Path) -> PoseTable:
    """A TUM ``groundtruth.txt`` (``t tx ty tz qx qy qz qw``) as a ``PoseTable``."""
    rows = []
    for number, fields in read_list_file(path, min_fields=8, max_fields=8, what="TUM groundtruth file"):
        row = [parse_float(v, path, number, name) for v, name in zip(fields, GT_FIELDS)]
        if np.linalg.norm(row[4:]) < 1e-12:
            raise DataError(f"{path}:{number}: zero quaternion")
        rows.append(row)
    data = np.asarray(rows, dtype=np.float64).reshape(-1, 8)
    return PoseTable(data[:, 0], data[:, 1:4], data[:, 4:8])


class TumDataset(RGBDDataset):
    """TUM RGB-D frames with depth, intrinsics and ground-truth poses; see the module docstring."""

    dataset_name = "tum"

    def __init__(
        self,
        root: PathLike,
        split: str | None = None,
        *,
        camera: str | None = None,
        tolerance: float = 0.02,
        pose: str = "interpolate",
        pose_tolerance: float | None = None,
        require_pose: bool = False,
        associations: PathLike | None = None,
        depth_scale: float = 5000.0,
        undistort: bool = True,
        min_depth: float = 1e-3,
        max_depth: float = 10.0,
        transform: Transform | None = None,
    ) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=depth_scale)
        self.root = check_root(root, "TUM root folder")
        if camera is not None:
            camera = _normalise_camera(camera)
        if pose not in ("interpolate", "nearest"):
            raise ValueError(f"pose must be 'interpolate' or 'nearest', got {pose!r}")
        self.camera = camera
        self.tolerance = check_positive(tolerance, "tolerance")
        self.pose_tolerance = check_positive(tolerance if pose_tolerance is None else pose_tolerance, "pose_tolerance")
        self.pose_mode = pose
        self.undistort = bool(undistort)
        self._undistorters: dict[str, Any] = {}
        self.num_without_pose = 0
        self.items: list[TumFrame] = []
        for seq_dir in self._sequence_dirs(split, associations):
            frames = self._frames(seq_dir, associations)
            self.num_without_pose += sum(f.pose is None for f in frames)
            self.items += [f for f in frames if f.pose is not None] if require_pose else frames

    def _sequence_dirs(self, split: str | None, associations: PathLike | None = None) -> list[Path]:
        if split is None and associations is not None and not (self.root / "rgb.txt").is_file() \
                and resolve_option_path(self.root, associations).is_file():
            return [self.root]  # a folder with only an association file (e.g. an ORB-SLAM2 RGB-D recording)
        if split is not None:
            seq = self.root / split
            if not (seq / "rgb.txt").is_file():
                raise DataError(f"{seq / 'rgb.txt'}: TUM sequence {split!r} not found")
            return [seq]
        if (self.root / "rgb.txt").is_file():
            return [self.root]
        seqs = sorted(p for p in self.root.iterdir() if (p / "rgb.txt").is_file())
        if not seqs:
            raise DataError(f"{self.root}: no rgb.txt here nor in its sub-folders (not a TUM sequence)")
        return seqs

    def _frames(self, seq_dir: Path, associations: PathLike | None) -> list[TumFrame]:
        if associations is not None:
            pairs = self._read_associations(resolve_option_path(seq_dir, associations))
        else:
            rgb_t, rgb_p = read_timestamps(seq_dir / "rgb.txt")
            dep_t, dep_p = read_timestamps(seq_dir / "depth.txt")
            matches = associate(np.array(rgb_t, dtype=np.float64), np.array(dep_t, dtype=np.float64), self.tolerance)
            pairs = [(rgb_t[i], rgb_p[i], dep_t[j], dep_p[j]) for i, j in matches]
        gt_path = seq_dir / "groundtruth.txt"
        table = read_groundtruth(gt_path) if gt_path.is_file() else None
        camera = self.camera or camera_from_path(seq_dir)
        frames = []
        for k, (t_rgb, p_rgb, t_dep, p_dep) in enumerate(pairs):
            if table is not None:
                T, how = table.pose_at(float(t_rgb), self.pose_tolerance, self.pose_mode)
            else:
                T, how = None, "none"
            frames.append(
                TumFrame(seq_dir.name, k, t_rgb, resolve_listed_path(seq_dir, p_rgb), t_dep,
                         resolve_listed_path(seq_dir, p_dep), T, how, camera)
            )
        return frames

    @staticmethod
    def _read_associations(path: Path) -> list[tuple[str, str, str, str]]:
        pairs = []
        for number, f in read_list_file(path, min_fields=4, max_fields=4, what="TUM associations file"):
            parse_float(f[0], path, number, "rgb timestamp")
            parse_float(f[2], path, number, "depth timestamp")
            pairs.append((f[0], f[1], f[2], f[3]))
        return pairs

    def load(self, item: TumFrame) -> dict[str, Any]:
        rgb, depth = load_rgbd(item.rgb, item.depth, self.depth_scale)
        meta: dict[str, Any] = {
            "depth_scale": self.depth_scale,
            "sequence": item.sequence,
            "frame": item.frame,
            "timestamp": float(item.rgb_time),
            "depth_timestamp": float(item.depth_time),
            "has_pose": item.pose is not None,
            "pose_source": item.pose_source,
            "camera": item.camera or "unknown",
        }
        K = None
        if item.camera is not None:
            (fx, fy, cx, cy), dist = CAMERAS[item.camera]
            K = pinhole(fx, fy, cx, cy)
            meta["distortion"] = list(dist)
            meta["undistorted"] = False
            if self.undistort and has_distortion(dist):
                if item.camera not in self._undistorters:
                    self._undistorters[item.camera] = Undistorter(K, dist)
                rgb, depth = self._undistorters[item.camera](rgb, depth)
                meta["undistorted"] = True
        return self.make(rgb, depth, f"{item.sequence}/{item.rgb_time}", meta=meta, K=K, pose=item.pose)

    def sequence_key(self, index: int) -> tuple[str, int] | None:
        item = self.items[index]
        return item.sequence, item.frame


def _normalise_camera(camera: str) -> str:
    match = _CAMERA_RE.fullmatch(camera.strip().lower())
    if match is None:
        raise ValueError(f"camera must be one of fr1, fr2, fr3 (or freiburg1/2/3), got {camera!r}")
    return f"fr{match.group(1)}"
