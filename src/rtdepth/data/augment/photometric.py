"""Photometric augmentations: they change the image only (depth, instances, K untouched).

Default ranges follow EMTNet's training (gamma ∈ [0.9, 1.1], brightness ∈ [0.9, 1.1] for KITTI and
[0.75, 1.25] for NYU, per-channel colour gains ∈ [0.9, 1.1]); the RMS paper gives no values. Results are
clipped to [0, 1].
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch

from ._common import RngLike, Sample, add_note, as_rng, check_range, check_sample, copy_sample

# ITU-R BT.601 luma weights, used for the grey image that saturation blends towards.
LUMA = (0.299, 0.587, 0.114)


def _finite(x: float, what: str, fn: str, *, positive: bool = False) -> float:
    x = float(x)
    if not math.isfinite(x) or (positive and x <= 0) or (not positive and x < 0):
        raise ValueError(f"{fn}: {what} must be a finite {'positive' if positive else 'non-negative'} number, got {x}")
    return x


def gaussian_noise(sample: Sample, std: float, rng: RngLike = None) -> Sample:
    """``image' = clip(image + n, 0, 1)`` with ``n ~ N(0, std²)`` i.i.d. per pixel and channel."""
    check_sample(sample, "gaussian_noise")
    std = _finite(std, "std", "gaussian_noise")
    noise = as_rng(rng).standard_normal(tuple(sample["image"].shape), dtype=np.float32) * np.float32(std)
    out = copy_sample(sample)
    out["image"] = (sample["image"] + torch.from_numpy(noise)).clamp_(0.0, 1.0)
    add_note(out, f"noise({std:.4f})")
    return out


def brightness(sample: Sample, factor: float) -> Sample:
    """``image' = clip(d · image, 0, 1)`` with ``d = factor``."""
    check_sample(sample, "brightness")
    d = _finite(factor, "factor", "brightness")
    out = copy_sample(sample)
    out["image"] = (sample["image"] * d).clamp_(0.0, 1.0)
    add_note(out, f"brightness({d:.4f})")
    return out


def gamma(sample: Sample, g: float) -> Sample:
    """``image' = image ** γ`` (γ < 1 brightens the mid-tones, γ > 1 darkens them)."""
    check_sample(sample, "gamma")
    g = _finite(g, "gamma", "gamma", positive=True)
    out = copy_sample(sample)
    out["image"] = sample["image"].clamp(0.0, 1.0).pow(g)
    add_note(out, f"gamma({g:.4f})")
    return out


def color(sample: Sample, gains: Sequence[float] = (1.0, 1.0, 1.0), saturation: float = 1.0) -> Sample:
    """Per-channel gains, then saturation about the grey image.

    ``x_c = g_c · image_c``; ``y = Y(x) + σ·(x − Y(x))`` with ``Y = 0.299 R + 0.587 G + 0.114 B`` and
    ``σ = saturation`` (0 = grey, 1 = unchanged); clipped to [0, 1].
    """
    check_sample(sample, "color")
    gains = [float(v) for v in gains]
    if len(gains) != 3 or not all(math.isfinite(v) and v >= 0 for v in gains):
        raise ValueError(f"color: gains must be three non-negative numbers (R, G, B), got {gains}")
    sat = _finite(saturation, "saturation", "color")
    x = sample["image"] * torch.tensor(gains, dtype=torch.float32).view(3, 1, 1)
    if sat != 1.0:
        grey = (x * torch.tensor(LUMA, dtype=torch.float32).view(3, 1, 1)).sum(0, keepdim=True)
        x = grey + sat * (x - grey)
    out = copy_sample(sample)
    out["image"] = x.clamp_(0.0, 1.0)
    add_note(out, f"color({gains[0]:.3f},{gains[1]:.3f},{gains[2]:.3f};{sat:.3f})")
    return out


# -- random versions -----------------------------------------------------------------------------------


def random_noise(sample: Sample, rng: RngLike = None, std_range: tuple[float, float] = (0.005, 0.03)) -> Sample:
    """Gaussian noise with ``std`` drawn uniformly from ``std_range``."""
    lo, hi = check_range(std_range, "random_noise: std_range", low=0.0)
    g = as_rng(rng)
    return gaussian_noise(sample, g.uniform(lo, hi), g)


def random_brightness(sample: Sample, rng: RngLike = None, factor_range: tuple[float, float] = (0.9, 1.1)) -> Sample:
    """Brightness factor drawn uniformly from ``factor_range``."""
    lo, hi = check_range(factor_range, "random_brightness: factor_range", low=0.0)
    return brightness(sample, as_rng(rng).uniform(lo, hi))


def random_gamma(sample: Sample, rng: RngLike = None, gamma_range: tuple[float, float] = (0.9, 1.1)) -> Sample:
    """Gamma drawn uniformly from ``gamma_range``."""
    lo, hi = check_range(gamma_range, "random_gamma: gamma_range", low=1e-6)
    return gamma(sample, as_rng(rng).uniform(lo, hi))


def random_color(
    sample: Sample,
    rng: RngLike = None,
    gain_range: tuple[float, float] = (0.9, 1.1),
    saturation_range: tuple[float, float] = (1.0, 1.0),
) -> Sample:
    """Three gains drawn independently from ``gain_range``, saturation from ``saturation_range``."""
    glo, ghi = check_range(gain_range, "random_color: gain_range", low=0.0)
    slo, shi = check_range(saturation_range, "random_color: saturation_range", low=0.0)
    g = as_rng(rng)
    gains = g.uniform(glo, ghi, size=3)
    return color(sample, tuple(gains.tolist()), g.uniform(slo, shi))


__all__ = [
    "LUMA",
    "brightness",
    "color",
    "gamma",
    "gaussian_noise",
    "random_brightness",
    "random_color",
    "random_gamma",
    "random_noise",
]
