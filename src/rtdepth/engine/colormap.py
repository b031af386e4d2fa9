"""Colour-mapped depth images for viewing (OpenCV colour maps: turbo, plasma, magma; or gray).

Depth ``d`` is mapped to ``t = (vmax − d) / (vmax − vmin)`` clipped to [0, 1], so near is the hot end of
the map (turbo: red, gray: white) and far the cold end; the range defaults to the 2nd–98th percentile of
the valid depths of the image. Invalid pixels (≤ 0, NaN, inf) are black.
"""

from __future__ import annotations

import cv2
import numpy as np

COLORMAPS = {"turbo": cv2.COLORMAP_TURBO, "plasma": cv2.COLORMAP_PLASMA, "magma": cv2.COLORMAP_MAGMA, "gray": None}
#: maps used internally besides the depth choices above (the error pictures of :mod:`.visualize`)
_EXTRA_MAPS = {"inferno": cv2.COLORMAP_INFERNO}


def apply_colormap(t: np.ndarray, colormap: str) -> np.ndarray:
    """uint8 RGB ``[H,W,3]`` of values ``t`` in [0, 1] (clipped) through ``colormap`` (0 → its first colour)."""
    table = {**COLORMAPS, **_EXTRA_MAPS}
    if colormap not in table:
        raise ValueError(f"colormap must be one of {sorted(table)}, got {colormap!r}")
    gray = np.round(np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0) * 255.0).astype(np.uint8)
    cmap = table[colormap]
    if cmap is None:
        return np.repeat(gray[..., None], 3, axis=2)
    return cv2.cvtColor(cv2.applyColorMap(gray, cmap), cv2.COLOR_BGR2RGB)


def colorize(depth: np.ndarray, colormap: str = "turbo", vmin: float | None = None,
             vmax: float | None = None) -> np.ndarray:
    """uint8 RGB ``[H,W,3]`` picture of depth ``[H,W]`` (metres); see the module docstring for the mapping."""
    if colormap not in COLORMAPS:
        raise ValueError(f"colormap must be one of {sorted(COLORMAPS)}, got {colormap!r}")
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth must be [H,W], got shape {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [2.0, 98.0])
    else:
        lo, hi = 0.0, 1.0
    lo = float(lo if vmin is None else vmin)
    hi = float(hi if vmax is None else vmax)
    if hi <= lo:
        hi = lo + 1e-6
    rgb = apply_colormap((hi - np.where(valid, depth, hi)) / (hi - lo), colormap)
    rgb[~valid] = 0
    return rgb
