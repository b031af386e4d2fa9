"""Depth maps → response bodies: 16-bit PNG (millimetres), .npy (float32 metres), colour PNG, JSON stats, PLY.

The encodings are the ones ``rtdepth predict`` writes (same scale, same colour maps, same PLY writer), as
bytes instead of files.
"""

from __future__ import annotations

import io
import math
from typing import Any

import cv2
import numpy as np

from ..data.io import depth_to_uint16
from ..engine.colormap import colorize
from ..engine.ply import depth_to_points, encode_ply
from ..engine.predict import DEPTH_PNG_SCALE

FORMATS = ("png16", "npy", "color", "json")
MEDIA_TYPES = {"png16": "image/png", "npy": "application/x-npy", "color": "image/png",
               "json": "application/json", "ply": "application/x-ply"}


def png16_bytes(depth: np.ndarray) -> bytes:
    """uint16 PNG of ``round(depth · 1000)`` (millimetres; 0 = invalid; saturates at 65.535 m)."""
    ok, buf = cv2.imencode(".png", depth_to_uint16(depth, DEPTH_PNG_SCALE))
    if not ok:
        raise RuntimeError("OpenCV could not encode the depth PNG")
    return buf.tobytes()


def npy_bytes(depth: np.ndarray) -> bytes:
    """NumPy ``.npy`` (format 1.0) of float32 metres ``[H,W]``."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(depth, dtype=np.float32))
    return buf.getvalue()


def color_bytes(depth: np.ndarray, colormap: str = "turbo") -> bytes:
    """Colour-mapped depth as an 8-bit RGB PNG (:func:`rtdepth.engine.colormap.colorize`)."""
    rgb = colorize(depth, colormap)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("OpenCV could not encode the colour PNG")
    return buf.tobytes()


def depth_stats(depth: np.ndarray) -> dict[str, Any]:
    """Size and statistics of the valid (finite, > 0) depths, metres."""
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    v = d[valid]
    stats: dict[str, Any] = {"width": int(d.shape[1]), "height": int(d.shape[0]), "units": "m",
                             "valid_fraction": float(valid.mean()) if d.size else 0.0}
    if v.size:
        p2, p50, p98 = np.percentile(v, [2, 50, 98])
        stats.update(min=float(v.min()), max=float(v.max()), mean=float(v.mean()), median=float(p50),
                     p2=float(p2), p98=float(p98))
    else:
        stats.update(min=None, max=None, mean=None, median=None, p2=None, p98=None)
    return stats


def ply_bytes(depth: np.ndarray, K: np.ndarray, rgb: np.ndarray, max_points: int) -> tuple[bytes, int, int]:
    """Coloured PLY of the back-projected depth; the stride ``k = ceil(sqrt(H·W / max_points))`` keeps the
    cloud under ``max_points``. Returns ``(bytes, points, stride)``."""
    H, W = depth.shape
    stride = max(1, math.ceil(math.sqrt(H * W / max_points)))
    pts, cols = depth_to_points(depth, K, rgb, stride)
    return encode_ply(pts, cols), int(len(pts)), stride
