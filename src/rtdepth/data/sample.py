"""The sample contract: what every dataset item looks like.

A sample is a plain ``dict`` (so the default ``collate`` batches it):

==============  =================================  =============================================
key             type                               meaning
==============  =================================  =============================================
``image``       float32 ``[3,H,W]`` in [0, 1]      RGB, never normalised in the dataset
``depth``       float32 ``[1,H,W]``, metres        ``0`` marks invalid pixels; never NaN/inf
``instances``   int32 ``[H,W]`` (optional)         0 = background, k = object k
``K``           float32 ``[3,3]`` (optional)       pinhole intrinsics at this resolution
``pose``        float32 ``[4,4]`` (optional)       camera-to-world
``meta``        dict                               ``dataset``, ``name``, ``min_depth``, ``max_depth``, …
==============  =================================  =============================================
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

REQUIRED_KEYS = ("image", "depth", "meta")
REQUIRED_META = ("dataset", "name", "min_depth", "max_depth")


def sanitize_depth(depth: np.ndarray) -> np.ndarray:
    """Return float32 depth with NaN, inf and negative values set to 0 (invalid)."""
    depth = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(depth) | (depth < 0)
    if bad.any():
        depth = depth.copy()
        depth[bad] = 0.0
    return depth


def image_tensor(rgb: np.ndarray) -> torch.Tensor:
    """uint8 RGB ``[H,W,3]`` → float ``[3,H,W]`` in [0, 1]: the contract's image from a decoded frame (any
    strides: a flipped or cropped view is made contiguous first)."""
    return torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float().div_(255.0)


def make_sample(
    image: np.ndarray,
    depth: np.ndarray,
    meta: dict[str, Any],
    *,
    instances: np.ndarray | None = None,
    K: np.ndarray | None = None,
    pose: np.ndarray | None = None,
) -> dict[str, Any]:
    """Build a contract sample from NumPy arrays.

    ``image``: uint8 ``[H,W,3]`` or float ``[H,W,3]`` in [0,1]; ``depth``: ``[H,W]`` metres (0 = invalid);
    ``instances``: integer ``[H,W]``. Shapes are checked against each other; the error names the sample.
    """
    name = meta.get("name", "?")
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"sample {name!r}: image must be HxWx3 RGB, got shape {image.shape}")
    if image.dtype == np.uint8:
        image_f = image.astype(np.float32) / 255.0
    else:
        image_f = np.clip(image.astype(np.float32), 0.0, 1.0)
    depth = sanitize_depth(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.shape != image.shape[:2]:
        raise ValueError(f"sample {name!r}: depth shape {depth.shape} does not match image {image.shape[:2]}")
    out: dict[str, Any] = {
        "image": torch.from_numpy(np.ascontiguousarray(image_f.transpose(2, 0, 1))),
        "depth": torch.from_numpy(np.ascontiguousarray(depth))[None],
    }
    if instances is not None:
        instances = np.asarray(instances)
        if instances.shape != image.shape[:2]:
            raise ValueError(
                f"sample {name!r}: instances shape {instances.shape} does not match image {image.shape[:2]}"
            )
        out["instances"] = torch.from_numpy(instances.astype(np.int32))
    if K is not None:
        K = np.asarray(K, dtype=np.float32)
        if K.shape != (3, 3):
            raise ValueError(f"sample {name!r}: K must be 3x3, got {K.shape}")
        out["K"] = torch.from_numpy(K.copy())
    if pose is not None:
        pose = np.asarray(pose, dtype=np.float32)
        if pose.shape != (4, 4):
            raise ValueError(f"sample {name!r}: pose must be 4x4, got {pose.shape}")
        out["pose"] = torch.from_numpy(pose.copy())
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise ValueError(f"sample {name!r}: meta lacks {missing}")
    out["meta"] = dict(meta)
    return out


def validate_sample(sample: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming the key if ``sample`` breaks the contract (used by tests and readers)."""
    for key in REQUIRED_KEYS:
        if key not in sample:
            raise ValueError(f"sample lacks key {key!r}")
    img, dep = sample["image"], sample["depth"]
    if not (isinstance(img, torch.Tensor) and img.dtype == torch.float32 and img.ndim == 3 and img.shape[0] == 3):
        raise ValueError(f"image must be float32 [3,H,W], got {getattr(img, 'dtype', type(img))} {tuple(img.shape)}")
    if img.min() < 0 or img.max() > 1:
        raise ValueError("image values must lie in [0, 1]")
    H, W = img.shape[1:]
    if not (isinstance(dep, torch.Tensor) and dep.dtype == torch.float32 and tuple(dep.shape) == (1, H, W)):
        raise ValueError(f"depth must be float32 [1,{H},{W}], got {getattr(dep, 'dtype', type(dep))} {tuple(dep.shape)}")
    if not torch.isfinite(dep).all() or (dep < 0).any():
        raise ValueError("depth must be finite and >= 0 (0 = invalid)")
    if "instances" in sample:
        ins = sample["instances"]
        if ins.dtype != torch.int32 or tuple(ins.shape) != (H, W):
            raise ValueError(f"instances must be int32 [{H},{W}], got {ins.dtype} {tuple(ins.shape)}")
    if "K" in sample and tuple(sample["K"].shape) != (3, 3):
        raise ValueError(f"K must be [3,3], got {tuple(sample['K'].shape)}")
    if "pose" in sample and tuple(sample["pose"].shape) != (4, 4):
        raise ValueError(f"pose must be [4,4], got {tuple(sample['pose'].shape)}")
    meta = sample["meta"]
    missing = [k for k in REQUIRED_META if k not in meta]
    if missing:
        raise ValueError(f"meta lacks {missing}")


def sample_name(sample: dict[str, Any]) -> str:
    """``meta["name"]`` of a sample, ``"?"`` when it has none (for error messages)."""
    meta = sample.get("meta")
    return str(meta.get("name", "?")) if isinstance(meta, dict) else "?"


def crop_sample(sample: dict[str, Any], top: int, left: int, size: tuple[int, int]) -> dict[str, Any]:
    """Crop ``size = (h, w)`` at ``(top, left)`` from image, depth and instances (exact slices); the principal
    point shifts, ``cx' = cx − left``, ``cy' = cy − top`` (focal lengths unchanged). Other keys (pose, meta)
    are shared with the input, which is not modified. A window outside the image is a ``ValueError``."""
    H, W = sample["image"].shape[-2:]
    h, w = int(size[0]), int(size[1])
    top, left = int(top), int(left)
    if not (h > 0 and w > 0 and 0 <= top and 0 <= left and top + h <= H and left + w <= W):
        raise ValueError(f"sample {sample_name(sample)!r}: crop {w}x{h} at (x={left}, y={top}) does not fit "
                         f"the {W}x{H} image")
    out = dict(sample)
    out["image"] = sample["image"][:, top:top + h, left:left + w].contiguous()
    out["depth"] = sample["depth"][:, top:top + h, left:left + w].contiguous()
    if "instances" in sample:
        out["instances"] = sample["instances"][top:top + h, left:left + w].contiguous()
    if "K" in sample:
        K = sample["K"].clone()
        K[0, 2] -= left
        K[1, 2] -= top
        out["K"] = K
    return out
