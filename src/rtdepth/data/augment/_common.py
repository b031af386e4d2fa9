"""Helpers shared by the augmentation modules: input checks, copying, RNG coercion, meta notes.

Every augmentation takes a contract sample (``rtdepth.data.sample``) and returns a *new* one; inputs are
never modified (tensors are replaced, ``meta`` is deep-copied).
"""

from __future__ import annotations

import copy
from typing import Any, Mapping

import cv2
import numpy as np
import torch

Sample = dict[str, Any]
RngLike = np.random.Generator | int | None


def check_sample(sample: Any, fn: str, *, need_instances: bool = False) -> tuple[int, int]:
    """Check the parts of the sample contract an augmentation relies on; return ``(H, W)``.

    Errors name the function, the key, the expected and the actual shape or type.
    """
    if not isinstance(sample, Mapping):
        raise TypeError(f"{fn}: sample must be a dict, got {type(sample).__name__}")
    for key in ("image", "depth", "meta"):
        if key not in sample:
            raise ValueError(f"{fn}: sample lacks key {key!r}")
    img, dep = sample["image"], sample["depth"]
    if not (isinstance(img, torch.Tensor) and img.dtype == torch.float32 and img.ndim == 3 and img.shape[0] == 3):
        raise ValueError(
            f"{fn}: sample['image'] must be a float32 tensor [3,H,W], got "
            f"{getattr(img, 'dtype', type(img).__name__)} {tuple(getattr(img, 'shape', ()))}"
        )
    H, W = int(img.shape[1]), int(img.shape[2])
    if not (isinstance(dep, torch.Tensor) and dep.dtype == torch.float32 and tuple(dep.shape) == (1, H, W)):
        raise ValueError(
            f"{fn}: sample['depth'] must be a float32 tensor [1,{H},{W}] (matching the image), got "
            f"{getattr(dep, 'dtype', type(dep).__name__)} {tuple(getattr(dep, 'shape', ()))}"
        )
    if "instances" in sample:
        ins = sample["instances"]
        if not (isinstance(ins, torch.Tensor) and ins.dtype == torch.int32 and tuple(ins.shape) == (H, W)):
            raise ValueError(
                f"{fn}: sample['instances'] must be an int32 tensor [{H},{W}], got "
                f"{getattr(ins, 'dtype', type(ins).__name__)} {tuple(getattr(ins, 'shape', ()))}"
            )
    elif need_instances:
        raise ValueError(f"{fn}: sample {sample['meta'].get('name', '?')!r} has no 'instances' (needed to cut objects)")
    if "K" in sample and tuple(sample["K"].shape) != (3, 3):
        raise ValueError(f"{fn}: sample['K'] must be [3,3], got {tuple(sample['K'].shape)}")
    if "pose" in sample and tuple(sample["pose"].shape) != (4, 4):
        raise ValueError(f"{fn}: sample['pose'] must be [4,4], got {tuple(sample['pose'].shape)}")
    if not isinstance(sample["meta"], Mapping):
        raise ValueError(f"{fn}: sample['meta'] must be a dict, got {type(sample['meta']).__name__}")
    return H, W


def check_same_size(a: Sample, b: Sample, fn: str) -> None:
    """Raise naming both samples when their image sizes differ."""
    sa, sb = tuple(a["image"].shape[1:]), tuple(b["image"].shape[1:])
    if sa != sb:
        raise ValueError(
            f"{fn}: samples {a['meta'].get('name', '?')!r} {sa} and {b['meta'].get('name', '?')!r} {sb} "
            "must have the same (H, W)"
        )


def copy_sample(sample: Mapping[str, Any]) -> Sample:
    """Shallow copy of the dict with a deep copy of ``meta`` (tensors are replaced, never edited in place)."""
    out = dict(sample)
    out["meta"] = copy.deepcopy(dict(sample["meta"]))
    return out


def add_note(sample: Sample, note: str) -> None:
    """Append ``note`` to ``meta['augment']``, a ``+``-joined string log of what was applied."""
    prev = sample["meta"].get("augment", "")
    sample["meta"]["augment"] = f"{prev}+{note}" if prev else note


def as_rng(rng: RngLike) -> np.random.Generator:
    """A NumPy ``Generator`` from a generator, a seed, or ``None`` (fresh entropy)."""
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def check_range(value: Any, name: str, *, low: float | None = None) -> tuple[float, float]:
    """Validate a ``(min, max)`` pair with ``min <= max`` (and ``min >= low`` when given)."""
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (min, max) pair of numbers, got {value!r}") from None
    if not (np.isfinite(a) and np.isfinite(b)) or a > b:
        raise ValueError(f"{name} must satisfy min <= max (finite), got {value!r}")
    if low is not None and a < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    return a, b


def warp_planes(planes: torch.Tensor, M: np.ndarray, out_hw: tuple[int, int], interpolation: int) -> torch.Tensor:
    """``cv2.warpAffine`` of each ``[H,W]`` plane of a ``[C,H,W]`` tensor (constant 0 outside).

    Warping the planes of the channel-first tensor avoids two full-image transposes.
    """
    arr = np.ascontiguousarray(planes.numpy())
    dsize = (int(out_hw[1]), int(out_hw[0]))
    out = np.empty((arr.shape[0], dsize[1], dsize[0]), dtype=arr.dtype)
    for c in range(arr.shape[0]):
        cv2.warpAffine(
            arr[c], M, dsize, dst=out[c], flags=interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
    return torch.from_numpy(out)


# -- instance classes -----------------------------------------------------------------------------


def class_of(meta: Mapping[str, Any], inst_id: int) -> str | None:
    """The class of instance ``inst_id`` from ``meta['instance_classes']`` (keys int or str), or ``None``."""
    classes = meta.get("instance_classes") or {}
    if inst_id in classes:
        return classes[inst_id]
    return classes.get(str(inst_id))


def key_like(meta: Mapping[str, Any], inst_id: int, fallback: Mapping[str, Any] | None = None) -> int | str:
    """``inst_id`` as a key of the same type as the existing keys of ``meta['instance_classes']``.

    JSON-loaded meta has string keys; in-memory meta usually int keys. With no keys, follow ``fallback``'s
    meta, else use int.
    """
    for m in (meta, fallback or {}):
        keys = list((m.get("instance_classes") or {}).keys())
        if keys:
            return str(inst_id) if isinstance(keys[0], str) else int(inst_id)
    return int(inst_id)


def next_free_id(sample: Mapping[str, Any]) -> int:
    """The smallest id larger than every id in ``instances`` and in ``meta['instance_classes']``."""
    top = 0
    if "instances" in sample and sample["instances"].numel():
        top = int(sample["instances"].max())
    for k in (sample["meta"].get("instance_classes") or {}):
        try:
            top = max(top, int(k))
        except (TypeError, ValueError):
            continue
    return top + 1


def present_ids(ids: np.ndarray, return_counts: bool = False) -> Any:
    """Sorted distinct values of an integer id map (with their pixel counts if asked).

    Uses a histogram (``np.bincount``) for non-negative ids below 2²⁰, several times faster than
    ``np.unique`` on a full image; falls back to ``np.unique`` otherwise.
    """
    flat = np.asarray(ids).ravel()
    if flat.size and flat.min() >= 0 and flat.max() < (1 << 20):
        counts = np.bincount(flat)
        values = np.flatnonzero(counts)
        return (values, counts[values]) if return_counts else values
    return np.unique(flat, return_counts=return_counts)


def prune_classes(meta: dict[str, Any], before: np.ndarray, after: np.ndarray) -> None:
    """Drop ``instance_classes`` entries of ids present in ``before`` but entirely gone from ``after``."""
    classes = meta.get("instance_classes")
    if not classes:
        return
    gone = set(present_ids(before).tolist()) - set(present_ids(after).tolist()) - {0}
    for i in gone:
        classes.pop(i, None)
        classes.pop(str(i), None)
