"""Depth maps → response bodies: 16-bit PNG (millimetres), .npy (float32 metres), colour PNG, JSON stats, PLY.

The encodings are the ones ``rtdepth predict`` writes (same scale, same colour maps, same PLY writer), as
bytes instead of files. PNGs are deflated at level :data:`PNG_LEVEL` (1): the same pixels as the default
level 3 in 1.3 ms instead of 3.4 ms for a 256×192 depth map, 12 KB instead of 8 KB
(``benchmarks/serve_overhead.py`` measures the service's whole added latency).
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
#: zlib level of the service's PNGs (lossless at every level; 1 is the fastest that still compresses well)
PNG_LEVEL = 1
#: each row stored as its difference from the row above (PNG filter "Up") instead of libpng's per-row choice
#: among all five filters: smooth depth deflates as well or better and the trial filtering is saved
_PNG = [cv2.IMWRITE_PNG_COMPRESSION, PNG_LEVEL,
        *((cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP) if hasattr(cv2, "IMWRITE_PNG_FILTER") else ())]
MEDIA_TYPES = {"png16": "image/png", "npy": "application/x-npy", "color": "image/png",
               "json": "application/json", "ply": "application/x-ply"}


def png16_bytes(depth: np.ndarray) -> bytes:
    """uint16 PNG of ``round(depth · 1000)`` (millimetres; 0 = invalid; saturates at 65.535 m)."""
    ok, buf = cv2.imencode(".png", depth_to_uint16(depth, DEPTH_PNG_SCALE), _PNG)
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
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), _PNG)
    if not ok:
        raise RuntimeError("OpenCV could not encode the colour PNG")
    return buf.tobytes()


def percentiles(sorted_values: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """``np.percentile``'s default (linear) percentiles of an ascending array: at position
    ``p = q/100 · (n − 1)``, ``v[⌊p⌋] + (v[⌊p⌋+1] − v[⌊p⌋]) · (p − ⌊p⌋)`` (one sort serves every ``q``; a sort
    of 49k floats is 2–3× faster than ``np.percentile``'s multi-point partition)."""
    n = sorted_values.size
    out = []
    for q in qs:
        pos = q / 100.0 * (n - 1)
        lo = int(math.floor(pos))
        hi = min(lo + 1, n - 1)
        a, b = float(sorted_values[lo]), float(sorted_values[hi])
        out.append(a + (b - a) * (pos - lo))
    return out


def depth_stats(depth: np.ndarray) -> dict[str, Any]:
    """Size and statistics of the valid (finite, > 0) depths, metres (the mean accumulated in float64)."""
    d = np.asarray(depth)
    if d.dtype not in (np.float32, np.float64):
        d = d.astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    n = int(np.count_nonzero(valid))
    v = np.sort(d if n == d.size else d[valid], axis=None)  # a model's depth is usually valid everywhere: no gather
    stats: dict[str, Any] = {"width": int(d.shape[1]), "height": int(d.shape[0]), "units": "m",
                             "valid_fraction": n / d.size if d.size else 0.0}
    if v.size:
        p2, p50, p98 = percentiles(v, (2, 50, 98))
        stats.update(min=float(v[0]), max=float(v[-1]), mean=float(v.mean(dtype=np.float64)), median=p50,
                     p2=p2, p98=p98)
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
