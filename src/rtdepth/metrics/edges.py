"""Edge maps of depth images: a Canny detector and the Euclidean distance to the nearest edge pixel.

:func:`canny` reproduces ``skimage.feature.canny`` (scikit-image ≤ 0.18, the version the iBims-1 evaluation
code was written against) with OpenCV and NumPy only:

1. Gaussian smoothing (σ, kernel radius ⌊4σ + 0.5⌋, zero padding) *normalised by the smoothed mask*,
   S = G∗(I·M) / (G∗M + ε), so that masked pixels (and the outside of the image) do not bleed in;
2. Sobel derivatives g_r (along rows) and g_c (along columns) of S, reflect-padded, magnitude √(g_r² + g_c²);
3. non-maximum suppression: a candidate is a pixel of the 3×3-eroded mask (which also drops the image border)
   with magnitude > 0; it is kept if its magnitude is ≥ the magnitudes interpolated at ± one step along the
   gradient: with w = min(|g_r|, |g_c|) / max(|g_r|, |g_c|), the sample ahead is (1 − w)·M[axial neighbour]
   + w·M[diagonal neighbour];
4. hysteresis: of the kept pixels with magnitude ≥ ``low``, the 8-connected components that contain a pixel
   with magnitude ≥ ``high`` are the edges.

The thresholds apply to the raw Sobel magnitude of the image as given: iBims-1 feeds min-max normalised depth
in [0, 1], σ = √2, low = 0.15, high = 0.3 (the values of the authors' evaluation script; some later copies
use 0.1 / 0.2).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

_K3 = np.ones((3, 3), np.uint8)


def gaussian_kernel1d(sigma: float, truncate: float = 4.0) -> np.ndarray:
    """The normalised 1-D Gaussian of ``scipy.ndimage.gaussian_filter``: radius ⌊truncate·σ + 0.5⌋."""
    radius = int(truncate * sigma + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    k = np.exp(-0.5 * x * x / (sigma * sigma))
    return k / k.sum()


def erode3(mask: np.ndarray) -> np.ndarray:
    """3×3 binary erosion with the outside of the image counted as False (border pixels are dropped)."""
    out = cv2.erode(mask.astype(np.uint8), _K3, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return out.astype(bool)


def dilate3(mask: np.ndarray) -> np.ndarray:
    """3×3 binary dilation (every pixel within Chebyshev distance 1 of a True pixel)."""
    out = cv2.dilate(mask.astype(np.uint8), _K3, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return out.astype(bool)


def _smooth_masked(image: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    k = gaussian_kernel1d(sigma)
    m = mask.astype(np.float64)
    masked = np.where(mask, image, 0.0)
    num = cv2.sepFilter2D(masked, cv2.CV_64F, k, k, borderType=cv2.BORDER_CONSTANT)
    den = cv2.sepFilter2D(m, cv2.CV_64F, k, k, borderType=cv2.BORDER_CONSTANT)
    return num / (den + np.finfo(np.float64).eps)


def canny(image: np.ndarray, sigma: float = math.sqrt(2.0), low: float = 0.15, high: float = 0.3,
          mask: np.ndarray | None = None) -> np.ndarray:
    """Canny edges (bool ``[H,W]``) of a float image, as ``skimage.feature.canny``; see the module docstring.

    ``mask`` (bool ``[H,W]``) limits detection to its pixels; pixels next to a masked one are never edges.
    """
    image = np.asarray(image, dtype=np.float64)
    if image.ndim != 2:
        raise ValueError(f"canny expects a 2-D image, got shape {image.shape}")
    if not 0 <= low <= high:
        raise ValueError(f"need 0 <= low <= high, got low={low}, high={high}")
    mask = np.ones(image.shape, bool) if mask is None else np.asarray(mask, bool)
    if mask.shape != image.shape:
        raise ValueError(f"canny mask shape {mask.shape} differs from image shape {image.shape}")
    if min(image.shape) < 3:
        return np.zeros(image.shape, bool)
    image = np.where(mask & np.isfinite(image), image, 0.0)
    smoothed = _smooth_masked(image, mask, sigma)
    g_r = cv2.Sobel(smoothed, cv2.CV_64F, 0, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
    g_c = cv2.Sobel(smoothed, cv2.CV_64F, 1, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
    mag = np.hypot(g_r, g_c)

    # non-maximum suppression along the gradient, interpolating between the axial and diagonal neighbours;
    # each pixel's test is independent and only pixels with magnitude >= low can become edges, so only those
    # are tested (the same result as testing every pixel, much faster)
    r, c = np.nonzero(erode3(mask) & (mag > 0) & (mag >= low))
    gr, gc, m = g_r[r, c], g_c[r, c], mag[r, c]
    ar, ac = np.abs(gr), np.abs(gc)
    row_major = ar >= ac
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(row_major, ac / ar, ar / ac)
    sr = np.where(gr >= 0, 1, -1)
    sc = np.where(gc >= 0, 1, -1)
    dr = np.where(row_major, sr, 0)   # axial neighbour: along the dominant gradient axis
    dc = np.where(row_major, 0, sc)
    ahead = w * mag[r + sr, c + sc] + (1 - w) * mag[r + dr, c + dc]
    behind = w * mag[r - sr, c - sc] + (1 - w) * mag[r - dr, c - dc]
    keep = (ahead <= m) & (behind <= m)
    r, c, m = r[keep], c[keep], m[keep]

    # hysteresis: 8-connected components of the low mask that touch the high mask
    low_mask = np.zeros(image.shape, np.uint8)
    low_mask[r, c] = 1
    n_labels, labels = cv2.connectedComponents(low_mask, connectivity=8)
    if n_labels <= 1:
        return low_mask.astype(bool)
    strong = m >= high
    good = np.zeros(n_labels, bool)
    good[np.unique(labels[r[strong], c[strong]])] = True  # strong pixels are low pixels: label 0 stays False
    return good[labels]


def distance_to_edges(edges: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance (float64, pixels) from every pixel to the nearest True pixel of ``edges``.

    OpenCV's ``distanceTransform`` with ``DIST_MASK_PRECISE``; ``inf`` everywhere when there is no edge.
    """
    edges = np.asarray(edges, bool)
    if not edges.any():
        return np.full(edges.shape, np.inf)
    src = np.where(edges, 0, 255).astype(np.uint8)
    return cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
