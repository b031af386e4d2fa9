"""Geometric augmentations applied jointly to image, depth, instances, K (and pose).

All of them go through one warp helper, :func:`warp_affine`: the image is resampled bilinearly, depth and
instances with **nearest** sampling, so a depth value is never averaged across an edge and an invalid (0)
pixel is never interpolated into a valid one; pixels that come from outside the frame get depth 0
(invalid), instance 0 and a black image.

Pixel coordinates have pixel centres at integers (``u`` = column, ``v`` = row). An affine map
``[u', v']ᵀ = A [u, v]ᵀ + t`` that is a zoom plus a shift changes the intrinsics as ``K' = [A t; 0 0 1] K``
(``fx' = s·fx``, ``cx' = s·cx + t_u``). Rotations keep ``K`` (see :func:`rotate`); the horizontal flip
mirrors ``cx`` (see :func:`hflip`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch

from ..sample import crop_sample
from ._common import RngLike, Sample, add_note, as_rng, check_range, check_sample, copy_sample, warp_planes


def warp_affine(
    sample: Sample,
    M: np.ndarray,
    out_size: tuple[int, int] | None = None,
    *,
    update_K: bool = True,
) -> Sample:
    """Warp a sample by the forward affine map ``M`` (2×3: source pixel → output pixel).

    ``out_size`` is ``(H, W)`` of the output (default: the input size). Image: bilinear; depth and
    instances: nearest; outside → 0. With ``update_K``, ``K' = [M; 0 0 1] · K`` (valid for zoom + shift;
    callers that rotate or mirror pass ``update_K=False`` and set ``K`` themselves).
    """
    H, W = check_sample(sample, "warp_affine")
    M = np.asarray(M, dtype=np.float64)
    if M.shape != (2, 3) or not np.isfinite(M).all():
        raise ValueError(f"warp_affine: M must be a finite 2x3 matrix, got shape {M.shape}")
    oh, ow = (H, W) if out_size is None else (int(out_size[0]), int(out_size[1]))
    if oh <= 0 or ow <= 0:
        raise ValueError(f"warp_affine: out_size must be positive (H, W), got {out_size}")
    out = copy_sample(sample)
    # bilinear weights are convex and the border is 0, so the image stays in [0, 1] up to rounding
    out["image"] = warp_planes(sample["image"], M, (oh, ow), cv2.INTER_LINEAR).clamp_(0.0, 1.0)
    out["depth"] = warp_planes(sample["depth"], M, (oh, ow), cv2.INTER_NEAREST)
    if "instances" in sample:
        out["instances"] = warp_planes(sample["instances"][None], M, (oh, ow), cv2.INTER_NEAREST)[0]
    if update_K and "K" in sample:
        A = np.vstack([M, [0.0, 0.0, 1.0]])
        out["K"] = torch.from_numpy((A @ sample["K"].double().numpy()).astype(np.float32))
    return out


def hflip(sample: Sample) -> Sample:
    """Mirror left ↔ right: ``u' = W − 1 − u``.

    K: ``cx' = W − 1 − cx`` (fx, fy, cy unchanged): the flipped image is the pinhole image of the mirrored
    scene ``X' = −X``. A pose (camera-to-world) becomes ``pose · diag(−1, 1, 1, 1)`` (a reflection, det −1).
    """
    H, W = check_sample(sample, "hflip")
    M = np.array([[-1.0, 0.0, W - 1.0], [0.0, 1.0, 0.0]])
    out = warp_affine(sample, M, update_K=False)
    if "K" in sample:
        K = sample["K"].clone()
        K[0, 2] = (W - 1) - K[0, 2]
        out["K"] = K
    if "pose" in sample:
        out["pose"] = sample["pose"] @ torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=sample["pose"].dtype))
    add_note(out, "hflip")
    return out


def rotate(sample: Sample, degrees: float) -> Sample:
    """Rotate in the image plane by ``degrees`` (positive = counter-clockwise on screen, OpenCV's convention).

    The rotation is about the principal point ``(cx, cy)`` when ``K`` is present (else the image centre).
    Rotating the image about the principal point is a roll of the camera about its optical axis: for square
    pixels (``fx == fy``, no skew) it is exact with ``K`` **unchanged** and depth unchanged at corresponding
    pixels (a roll keeps every point's Z); with ``fx != fy`` it is the usual small-angle approximation. It
    is *not* a pinhole K change, so ``K`` is kept and the angle is recorded in ``meta['rotation_deg']``
    (summed over repeated rotations). A pose becomes ``pose · R_zᵀ`` (``R_z`` maps old to new camera axes).
    Pixels rotated in from outside get depth 0 (invalid) and instance 0.
    """
    H, W = check_sample(sample, "rotate")
    degrees = float(degrees)
    if not math.isfinite(degrees):
        raise ValueError(f"rotate: degrees must be finite, got {degrees}")
    if "K" in sample:
        center = (float(sample["K"][0, 2]), float(sample["K"][1, 2]))
    else:
        center = ((W - 1) / 2.0, (H - 1) / 2.0)
    M = cv2.getRotationMatrix2D(center, degrees, 1.0)
    out = warp_affine(sample, M, update_K=False)
    if "pose" in sample:
        Rz = np.eye(4)
        Rz[:2, :2] = M[:, :2]  # normalised coordinates rotate like pixels: x' = R2 x
        out["pose"] = sample["pose"] @ torch.from_numpy(Rz.T.astype(np.float32)).to(sample["pose"].dtype)
    out["meta"]["rotation_deg"] = float(out["meta"].get("rotation_deg", 0.0)) + degrees
    add_note(out, f"rotate({degrees:.3f})")
    return out


def scale(sample: Sample, s: float) -> Sample:
    """Zoom by ``s`` about the image centre, keep the size, and divide depth by ``s``.

    ``u' = s·(u − c_u) + c_u`` with ``c = ((W−1)/2, (H−1)/2)``; image bilinear, depth/instances nearest,
    ``depth' = depth / s`` (an enlarged view is nearer), ``K': fx, fy ×s, cx' = s·cx + (1−s)·c_u``.
    Geometry stays consistent: back-projecting ``(u', v', depth')`` with ``K'`` gives the original point
    cloud scaled by ``1/s`` (a similarity), so every point still projects to where it is drawn. For
    ``s < 1`` the border comes from outside the frame and is invalid. The pose is unchanged (the scene
    shrinks by ``1/s``, so a scaled frame is not consistent with the other frames of a sequence).
    """
    H, W = check_sample(sample, "scale")
    s = float(s)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"scale: s must be a positive finite number, got {s}")
    cu, cv = (W - 1) / 2.0, (H - 1) / 2.0
    M = np.array([[s, 0.0, (1 - s) * cu], [0.0, s, (1 - s) * cv]])
    out = warp_affine(sample, M)
    out["depth"] = out["depth"] / s
    add_note(out, f"scale({s:.4f})")
    return out


def focal(sample: Sample, s: float) -> Sample:
    """Zoom by ``s`` about the image centre with depth **kept**: the same scene through a lens ``s``× longer.

    The warp is :func:`scale`'s (``u' = s·(u − c_u) + c_u``, ``fx, fy ×s``), but ``depth' = depth``: a point
    ``(X, Y, Z)`` projects to ``u' = s·fx·X/Z + cx'``, exactly where it is drawn, so the frame is what a camera
    with focal length ``s·fx`` at the same place would see. This is the augmentation for a model with a
    canonical camera (Metric3D): its label ``d·f_c/f`` changes by ``1/s`` as the apparent size changes by
    ``s``, so the network sees many focal lengths. (:func:`scale` divides depth by ``s`` as well, which suits a
    model without the transform; with it, the label would change by ``1/s²``.) For ``s < 1`` the border
    comes from outside the frame and is invalid. The pose is unchanged (same camera centre).
    """
    H, W = check_sample(sample, "focal")
    s = float(s)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"focal: s must be a positive finite number, got {s}")
    cu, cv = (W - 1) / 2.0, (H - 1) / 2.0
    out = warp_affine(sample, np.array([[s, 0.0, (1 - s) * cu], [0.0, s, (1 - s) * cv]]))
    add_note(out, f"focal({s:.4f})")
    return out


def translate(sample: Sample, tx: float, ty: float) -> Sample:
    """Shift the content by ``(tx, ty)`` pixels (right, down); uncovered pixels are invalid (depth 0).

    K: ``cx' = cx + tx``, ``cy' = cy + ty``. Integer shifts copy pixels exactly.
    """
    check_sample(sample, "translate")
    tx, ty = float(tx), float(ty)
    if not (math.isfinite(tx) and math.isfinite(ty)):
        raise ValueError(f"translate: shifts must be finite, got ({tx}, {ty})")
    out = warp_affine(sample, np.array([[1.0, 0.0, tx], [0.0, 1.0, ty]]))
    add_note(out, f"translate({tx:g},{ty:g})")
    return out


def crop(sample: Sample, top: int, left: int, height: int, width: int) -> Sample:
    """Cut the window ``[top, top+height) × [left, left+width)``; K: ``cx −= left``, ``cy −= top``."""
    H, W = check_sample(sample, "crop")
    top, left, height, width = int(top), int(left), int(height), int(width)
    if height <= 0 or width <= 0 or top < 0 or left < 0 or top + height > H or left + width > W:
        raise ValueError(
            f"crop: window top={top}, left={left}, height={height}, width={width} does not fit in the "
            f"{H}x{W} (HxW) sample {sample['meta'].get('name', '?')!r}"
        )
    out = crop_sample(copy_sample(sample), top, left, (height, width))  # exact slices, same K as warp_affine
    add_note(out, f"crop({top},{left},{height},{width})")
    return out


# -- random versions (parameters drawn from a NumPy Generator) ------------------------------------------


def random_hflip(sample: Sample, rng: RngLike = None) -> Sample:
    """Always flips (the probability lives in the recipe); ``rng`` is accepted for a uniform signature."""
    return hflip(sample)


def random_rotate(sample: Sample, rng: RngLike = None, max_degrees: float = 2.5) -> Sample:
    """Rotate by an angle drawn uniformly from ``[−max_degrees, max_degrees]`` (EMTNet: ±2.5°)."""
    if not (math.isfinite(max_degrees) and max_degrees >= 0):
        raise ValueError(f"random_rotate: max_degrees must be >= 0, got {max_degrees}")
    return rotate(sample, as_rng(rng).uniform(-max_degrees, max_degrees))


def random_scale(sample: Sample, rng: RngLike = None, scale_range: tuple[float, float] = (0.8, 1.25)) -> Sample:
    """Zoom by ``s`` drawn log-uniformly from ``scale_range`` (so zoom-in and zoom-out are symmetric)."""
    lo, hi = check_range(scale_range, "random_scale: scale_range", low=1e-6)
    s = math.exp(as_rng(rng).uniform(math.log(lo), math.log(hi)))
    return scale(sample, s)


def random_focal(sample: Sample, rng: RngLike = None, focal_range: tuple[float, float] = (1.0, 1.4)) -> Sample:
    """:func:`focal` with ``s`` drawn log-uniformly from ``focal_range``."""
    lo, hi = check_range(focal_range, "random_focal: focal_range", low=1e-6)
    return focal(sample, math.exp(as_rng(rng).uniform(math.log(lo), math.log(hi))))


def random_translate(sample: Sample, rng: RngLike = None, max_frac: float = 0.1) -> Sample:
    """Shift by whole pixels drawn uniformly from ``±max_frac`` of the width and height."""
    H, W = check_sample(sample, "random_translate")
    if not (0 <= max_frac <= 1):
        raise ValueError(f"random_translate: max_frac must lie in [0, 1], got {max_frac}")
    g = as_rng(rng)
    mx, my = int(round(max_frac * W)), int(round(max_frac * H))
    return translate(sample, int(g.integers(-mx, mx + 1)), int(g.integers(-my, my + 1)))


def random_crop(sample: Sample, size: tuple[int, int], rng: RngLike = None) -> Sample:
    """Crop a window of ``size`` = ``(h, w)`` at a uniformly random position (K shifted accordingly)."""
    H, W = check_sample(sample, "random_crop")
    h, w = (int(v) for v in size)
    if not (0 < h <= H and 0 < w <= W):
        raise ValueError(f"random_crop: crop size (h, w) = {(h, w)} must fit in the sample's {(H, W)}")
    g = as_rng(rng)
    return crop(sample, int(g.integers(0, H - h + 1)), int(g.integers(0, W - w + 1)), h, w)


__all__ = [
    "crop",
    "focal",
    "hflip",
    "random_crop",
    "random_focal",
    "random_hflip",
    "random_rotate",
    "random_scale",
    "random_translate",
    "rotate",
    "scale",
    "translate",
    "warp_affine",
]
