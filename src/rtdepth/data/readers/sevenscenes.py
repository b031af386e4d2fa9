"""Microsoft 7-Scenes sequences (Kinect v1)::

    SEQ/frame-000000.color.png|jpg   colour, 640×480
    SEQ/frame-000000.depth.png       uint16 millimetres; 0 and 65535 are invalid
    SEQ/frame-000000.pose.txt        4×4 camera-to-world matrix (KinectFusion)
    SEQ/camera-intrinsics.txt        3×3 K (optional; default fx = fy = 585, cx = 320, cy = 240)

``root`` is a sequence folder or a folder holding one (``seq-01/``, ``data/``…). ``split`` is ``SEQ``,
``SEQ:START:STOP[:STEP]`` or ``:START:STOP[:STEP]`` (frame numbers ``START ≤ n < STOP`` of the sequence, every
``STEP``-th; either end may be empty), so that a real train / validation split of one contiguous recording is two frame ranges with a gap
between them (``:0:300`` and ``:320:400``), which keeps near-duplicate neighbouring frames out of validation.

Colour and depth come from different sensors and are **not registered** in the original release; the one
published K (fx = fy = 585, cx 320, cy 240) is the depth camera's. ``register=False`` (the default) keeps the
release as it is: depth on its own pixels, ``K`` the depth camera's (consistent geometry for odometry and
fusion, colour off by several pixels). ``register=True`` brings the depth onto the colour pixels with the
affine map measured on these frames (``benchmarks/sevenscenes_registration.py``: the scale and shift that
best align depth edges with colour edges, fitted on even frames and checked on odd ones),

    u_c = cx + s·(u_d − cx) + t_x,   v_c = cy + s·(v_d − cy) + t_y      (nearest-neighbour resampling)

and gives the colour camera's K = (s·585, s·585, cx + t_x, cy + t_y): a colour focal length of ≈ 532 px
(Kinect v1's RGB camera is wider than its IR camera) and a shift ≈ the IR–RGB baseline's parallax at the
median depth. The parallax varies with depth (a constant shift is exact only at one depth), so a band
at depth discontinuities stays ambiguous: ``edge_margin=r`` (default 0: off) marks invalid every pixel
within ``r`` pixels of a jump ``|Δ log d| > edge_jump`` between 4-neighbours, so that supervision and
metrics skip it.
Frames are 30 Hz: ``meta["timestamp"] = frame / 30``.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from ..io import DataError, read_uint16_png
from .common import PathLike, RGBDDataset, Transform, as_matrix, check_positive, check_root, pinhole

_FRAME_RE = re.compile(r"^frame-(\d+)\.color\.(png|jpg|jpeg)$")
DEFAULT_K = (585.0, 585.0, 320.0, 240.0)
#: depth → colour pixels (scale s about the principal point, then shift t_x, t_y in pixels at 640×480);
#: measured by benchmarks/sevenscenes_registration.py (results in benchmarks/results/sevenscenes_registration.json)
REGISTRATION = {"scale": 0.91, "tx": -8.0, "ty": 0.0}
FPS = 30.0


def parse_frame_split(split: str | None) -> tuple[str | None, int | None, int | None, int]:
    """``SEQ`` / ``SEQ:START:STOP[:STEP]`` / ``:START:STOP[:STEP]`` → ``(sequence or None, start or None,
    stop or None, step)`` (every ``STEP``-th frame from ``START``; default 1)."""
    if split is None or ":" not in split:
        return split, None, None, 1
    parts = split.split(":")
    if len(parts) not in (3, 4):
        raise ValueError(f"7-Scenes split {split!r}: expected SEQ, SEQ:START:STOP[:STEP] or :START:STOP[:STEP]")
    try:
        start, stop = (int(v) if v.strip() else None for v in parts[1:3])
        step = int(parts[3]) if len(parts) == 4 and parts[3].strip() else 1
    except ValueError:
        raise ValueError(f"7-Scenes split {split!r}: START, STOP and STEP must be whole numbers") from None
    if start is not None and stop is not None and stop <= start:
        raise ValueError(f"7-Scenes split {split!r}: STOP must be greater than START")
    if step < 1:
        raise ValueError(f"7-Scenes split {split!r}: STEP must be >= 1")
    return parts[0] or None, start, stop, step


def mask_depth_edges(depth: np.ndarray, margin: int, jump: float = 0.1) -> np.ndarray:
    """``depth`` with 0 (invalid) wherever a pixel lies within ``margin`` pixels (Chebyshev) of a
    discontinuity, i.e. of a valid 4-neighbour pair with ``|log d_a − log d_b| > jump``."""
    valid = depth > 0
    logd = np.log(np.where(valid, depth, 1.0))
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(1, None), slice(None, -1)
        both = valid[tuple(a)] & valid[tuple(b)]
        step = both & (np.abs(logd[tuple(a)] - logd[tuple(b)]) > jump)
        edge[tuple(a)] |= step
        edge[tuple(b)] |= step
    if margin > 0 and edge.any():
        grown = edge.copy()
        for _ in range(margin):  # a 3×3 dilation per step: the Chebyshev ball of radius ``margin``
            g = grown.copy()
            g[1:] |= grown[:-1]
            g[:-1] |= grown[1:]
            g2 = g.copy()
            g2[:, 1:] |= g[:, :-1]
            g2[:, :-1] |= g[:, 1:]
            grown = g2
        edge = grown
    return np.where(edge, 0.0, depth).astype(np.float32)


def registration_matrix(K_depth: np.ndarray, scale: float, tx: float, ty: float) -> np.ndarray:
    """The 2×3 affine map from depth pixels to colour pixels: scale about ``K_depth``'s principal point, shift."""
    cx, cy = float(K_depth[0, 2]), float(K_depth[1, 2])
    return np.array([[scale, 0.0, (1 - scale) * cx + tx], [0.0, scale, (1 - scale) * cy + ty]], dtype=np.float64)


def registered_K(K_depth: np.ndarray, scale: float | None = None, tx: float | None = None,
                 ty: float | None = None) -> np.ndarray:
    """The colour camera's K implied by the registration: ``f_c = s·f_d``, ``c_c = c_d + t``."""
    s = REGISTRATION["scale"] if scale is None else scale
    tx = REGISTRATION["tx"] if tx is None else tx
    ty = REGISTRATION["ty"] if ty is None else ty
    K = np.array(K_depth, dtype=np.float64, copy=True)
    K[0, 0] *= s
    K[1, 1] *= s
    K[0, 2] += tx
    K[1, 2] += ty
    return K


def register_depth(depth: np.ndarray, K_depth: np.ndarray, scale: float | None = None, tx: float | None = None,
                   ty: float | None = None) -> np.ndarray:
    """``depth`` (depth-camera pixels) resampled onto the colour pixels by :func:`registration_matrix`
    (nearest neighbour, so no depth is invented across edges; pixels mapped from outside are 0)."""
    import cv2

    s = REGISTRATION["scale"] if scale is None else scale
    M = registration_matrix(K_depth, s, REGISTRATION["tx"] if tx is None else tx,
                            REGISTRATION["ty"] if ty is None else ty)
    H, W = depth.shape
    return cv2.warpAffine(depth.astype(np.float32), M, (W, H), flags=cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)


class SevenScenesDataset(RGBDDataset):
    """7-Scenes frames with depth (metres), intrinsics and ground-truth poses; see the module docstring."""

    dataset_name = "7scenes"

    def __init__(self, root: PathLike, split: str | None = None, *, min_depth: float = 1e-3, max_depth: float = 10.0,
                 register: bool = False, edge_margin: int = 0, edge_jump: float = 0.1,
                 transform: Transform | None = None) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=1000.0)
        self.root = check_root(root, "7-Scenes folder")
        if int(edge_margin) != edge_margin or edge_margin < 0:
            raise ValueError(f"edge_margin must be a whole number of pixels >= 0, got {edge_margin}")
        self.edge_margin, self.edge_jump = int(edge_margin), check_positive(edge_jump, "edge_jump")
        self.register = bool(register)
        sequence, start, stop, step = parse_frame_split(split)
        self.seq_dir = self._sequence_dir(sequence)
        items = sorted((int(m.group(1)), p) for p in self.seq_dir.iterdir() if (m := _FRAME_RE.match(p.name)))
        if not items:
            raise DataError(f"{self.seq_dir}: no frame-NNNNNN.color.png|jpg files (not a 7-Scenes sequence)")
        first = items[0][0] if start is None else start
        self.items = [(n, p) for n, p in items if n >= first and (stop is None or n < stop) and (n - first) % step == 0]
        if not self.items:
            raise DataError(f"{self.seq_dir}: no frames in {split!r} (the sequence has frames "
                            f"{items[0][0]}..{items[-1][0]})")
        k_path = self.seq_dir / "camera-intrinsics.txt"
        if k_path.is_file():
            try:
                values = np.loadtxt(k_path, dtype=np.float64)
            except ValueError as err:
                raise DataError(f"{k_path}: not a numeric 3x3 matrix ({err})") from None
            self.K = as_matrix(values, (3, 3), k_path, "K")
        else:
            self.K = pinhole(*DEFAULT_K)
        self.depth_K = self.K
        if self.register:
            self.K = registered_K(self.depth_K)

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
        if self.register:
            depth = register_depth(depth, self.depth_K)
        if self.edge_margin:
            depth = mask_depth_edges(depth, self.edge_margin, self.edge_jump)
        pose_path = color_path.with_name(f"{stem}.pose.txt")
        pose = None
        if pose_path.is_file():
            try:
                pose = as_matrix(np.loadtxt(pose_path, dtype=np.float64), (4, 4), pose_path, "pose")
            except ValueError as err:
                raise DataError(f"{pose_path}: not a numeric 4x4 matrix ({err})") from None
        meta = {"depth_scale": 1000.0, "sequence": self.seq_dir.name, "frame": number, "timestamp": number / FPS,
                "has_pose": pose is not None, "registered": self.register}
        return self.make(rgb, depth, f"{self.seq_dir.name}/{stem}", meta=meta, K=self.K, pose=pose)

    def sequence_key(self, index: int) -> tuple[str, int] | None:
        return self.seq_dir.name, self.items[index][0]
