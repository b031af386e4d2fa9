"""Metric depth across cameras: Metric3D's canonical-camera transform (label space).

An image taken with focal length ``f`` (pixels, at the resolution the network sees) shows an object of size
``S`` at depth ``d`` as ``f·S/d`` pixels. A network sees only pixels, so the same picture from a camera with
``f' = k·f`` is what the first camera would see at depth ``d/k``: metric depth is ambiguous up to ``f``
(Yin et al., *Metric3D*, ICCV 2023). The canonical-space transform removes the ambiguity: the network learns
depth in a canonical camera of focal length ``f_c``,

    d_c = d · f_c / f            (training labels, "CSTM_label")
    d   = d_c · f / f_c          (prediction, mapped back)

so that every training camera agrees on what a given picture means. ``f`` is the focal length at the
network's input: resizing an image of width ``W`` (focal ``fx``) to the input width ``w`` gives
``f = fx · w / W``; a crop keeps ``f``. Models carry ``canonical_focal`` (``f_c``, pixels) in their config;
``forward(image, focal)`` applies the map back. ``f_c`` only fixes units: any value works, one near the
training cameras' keeps the canonical depths inside the model's output range.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch

from ..data.camera import focal_from_fov  # noqa: F401 - the one focal-from-field-of-view formula

__all__ = ["focal_from_fov", "input_focal", "from_canonical", "to_canonical", "check_focal"]


def check_focal(value: float, name: str = "focal length") -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number of pixels, got {value}")
    return value


def input_focal(fx: float, image_width: int, input_width: int) -> float:
    """The focal length at the network input when an image ``image_width`` wide is resized to ``input_width``."""
    return check_focal(fx, "fx") * int(input_width) / int(image_width)


def _as_focal(focal: float | Sequence[float] | torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    f = torch.as_tensor(focal, dtype=like.dtype, device=like.device).reshape(-1, 1, 1, 1)
    if f.shape[0] not in (1, like.shape[0]):
        raise ValueError(f"focal: one value or one per image ({like.shape[0]}), got {f.shape[0]}")
    return f


def to_canonical(depth: torch.Tensor, focal: float | Sequence[float] | torch.Tensor, canonical: float) -> torch.Tensor:
    """``d_c = d · f_c / f`` for depth ``[B,1,H,W]`` and ``focal`` (one value or one per image)."""
    return depth * (float(canonical) / _as_focal(focal, depth))


def from_canonical(depth_c: torch.Tensor, focal: float | Sequence[float] | torch.Tensor, canonical: float) -> torch.Tensor:
    """``d = d_c · f / f_c``, the inverse of :func:`to_canonical`."""
    return depth_c * (_as_focal(focal, depth_c) / float(canonical))
