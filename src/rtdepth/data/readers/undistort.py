"""Lens undistortion from known coefficients (OpenCV's model ``k1 k2 p1 p2 k3``).

A normalised pinhole point ``(x, y)`` is seen by the lens at

    r² = x² + y²,   x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²),
                    y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y,

and lands on pixel ``K·[x_d, y_d, 1]``. Undistorting an image onto the same pinhole ``K`` samples, for each
output pixel, the distorted image at that pixel's ``(x_d, y_d)`` (``cv2.initUndistortRectifyMap``): colour
bilinearly, depth with the nearest neighbour (a bilinear mix across an edge is a depth nobody measured;
the depth of TUM's sequences is registered to the colour camera, so both use the colour lens). Pixels that
map outside the distorted image become 0 (invalid depth, black colour).
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np


def distort_points(xy: np.ndarray, coeffs: Sequence[float]) -> np.ndarray:
    """The lens model above on normalised points ``xy [N,2]`` → distorted normalised points."""
    k1, k2, p1, p2, k3 = (float(c) for c in coeffs)
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    return np.stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                     y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y], axis=1)


def has_distortion(coeffs: Sequence[float] | None) -> bool:
    return coeffs is not None and bool(np.any(np.asarray(coeffs, dtype=np.float64) != 0))


class Undistorter:
    """Undistort ``(rgb, depth)`` pairs of one camera onto its pinhole ``K``; the remap tables are built once
    per image size."""

    def __init__(self, K: np.ndarray, coeffs: Sequence[float]) -> None:
        coeffs = np.asarray(coeffs, dtype=np.float64).reshape(-1)
        if coeffs.size != 5 or not np.isfinite(coeffs).all():
            raise ValueError(f"distortion must be 5 finite numbers (k1, k2, p1, p2, k3), got {coeffs.tolist()}")
        self.K = np.asarray(K, dtype=np.float64)
        self.coeffs = coeffs
        self._maps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def maps(self, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """``(map_x, map_y)`` float32 ``[H,W]``: where each undistorted pixel samples the distorted image."""
        if size not in self._maps:
            H, W = size
            self._maps[size] = cv2.initUndistortRectifyMap(self.K, self.coeffs, None, self.K, (W, H), cv2.CV_32FC1)
        return self._maps[size]

    def __call__(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        mx, my = self.maps(rgb.shape[:2])
        rgb = cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        if depth is not None:
            if depth.shape != rgb.shape[:2]:
                raise ValueError(f"depth {depth.shape} and image {rgb.shape[:2]} differ in size: cannot undistort "
                                 "them together")
            depth = cv2.remap(depth, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return rgb, depth
