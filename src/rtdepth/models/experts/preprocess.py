"""The experts' preprocessing: the transformers image processors' resizing and normalisation, in torch.

:class:`Preprocess` holds what changes the pixels (target size, aspect-ratio rule, rounding multiple, resampling,
clamping, ZoeDepth's reflect padding, mean/std); :func:`preprocess_image` applies it to raw RGB in [0, 1] and
:func:`postprocess_depth` brings the head's output back to the input size, as ``post_process_depth_estimation``.
A weights folder's ``preprocessor_config.json`` is read by :func:`preprocess_from_processor_config`.

>>> prep = Preprocess(518, 518, keep_aspect_ratio=True, multiple=14, resample="bicubic", antialias=True,
...                   align_corners=False, clamp=True, mean=(0.5, 0.5, 0.5), std=(0.5, 0.5, 0.5))
>>> processor_size(480, 640, prep)  # VGA: scale 518/480 (closer to 1 than 518/640), sides multiples of 14
(518, 686)
>>> zoe_padding(480, 640)
(46, 53)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import torch
import torch.nn.functional as F

HALF = (0.5, 0.5, 0.5)
PREPROCESSOR_NAME = "preprocessor_config.json"
FIT_CHOICES = ("minimal", "lower_bound")
RESAMPLE_CHOICES = ("bicubic", "bilinear")
_PIL_RESAMPLE = {2: "bilinear", 3: "bicubic"}  # PIL.Image.Resampling codes used in preprocessor configs


@dataclass(frozen=True)
class Preprocess:
    """How an expert turns raw RGB in [0, 1] into the network's ``pixel_values`` (see the module docstring).

    ``height``/``width``: the processor's target size; ``keep_aspect_ratio``: scale both sides by one factor;
    ``fit``: which factor — ``"minimal"`` (the one closest to 1, transformers) or ``"lower_bound"`` (the larger,
    the DA-V2 reference); ``multiple``: each side rounded to a multiple of it; ``resample``/``antialias``/
    ``align_corners``: the ``F.interpolate`` call; ``clamp``: clip the resized image to [0, 1] (8-bit processors);
    ``pad``: ZoeDepth's reflect padding; ``mean``/``std``: normalisation after resizing.
    """

    height: int
    width: int
    keep_aspect_ratio: bool
    multiple: float
    resample: str
    antialias: bool
    align_corners: bool
    clamp: bool
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    pad: bool = False
    fit: str = "minimal"

    def __post_init__(self) -> None:
        if self.height <= 0 or self.width <= 0:
            raise ValueError(f"preprocess: height and width must be positive, got {self.height}×{self.width}")
        if not self.multiple > 0:
            raise ValueError(f"preprocess: multiple must be positive, got {self.multiple}")
        if self.resample not in RESAMPLE_CHOICES:
            raise ValueError(f"preprocess: resample must be one of {list(RESAMPLE_CHOICES)}, got {self.resample!r}")
        if self.fit not in FIT_CHOICES:
            raise ValueError(f"preprocess: fit must be one of {list(FIT_CHOICES)}, got {self.fit!r}")
        for key in ("mean", "std"):
            value = getattr(self, key)
            if len(value) != 3:
                raise ValueError(f"preprocess: {key} needs 3 values (RGB), got {value}")
        if min(self.std) <= 0:
            raise ValueError(f"preprocess: std must be positive, got {self.std}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["mean"], d["std"] = list(self.mean), list(self.std)
        return d

    def updated(self, overrides: dict[str, Any] | None, where: str = "preprocess") -> "Preprocess":
        """A copy with ``overrides`` applied; unknown keys are an error naming ``where``."""
        if not overrides:
            return self
        if not isinstance(overrides, dict):
            raise TypeError(f"{where} must be a dict of Preprocess fields, got {type(overrides).__name__}")
        known = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"{where}: unknown field(s) {unknown}; fields: {sorted(known)}")
        values = dict(overrides)
        for key in ("mean", "std"):
            if key in values:
                values[key] = tuple(float(v) for v in values[key])
        for key in ("height", "width"):
            if key in values:
                values[key] = int(values[key])
        return replace(self, **values)


def _round_to_multiple(value: float, multiple: float, min_value: float = 0.0) -> int:
    """``round(value / m) · m`` (Python's round, as the processors), rounded up instead when below ``min_value``."""
    x = round(value / multiple) * multiple
    if x < min_value:
        x = math.ceil(value / multiple) * multiple
    return max(int(x), int(math.ceil(multiple)))


def processor_size(height: int, width: int, prep: Preprocess) -> tuple[int, int]:
    """The size ``(h, w)`` the processor resizes an ``height×width`` image to.

    With s_h = T_h / H, s_w = T_w / W: ``keep_aspect_ratio`` uses one factor s for both sides — ``fit="minimal"``:
    the one with the smaller |1 − s| (ties: s_h); ``fit="lower_bound"``: max(s_h, s_w), and a side rounded below
    its target is rounded up instead. Each side is then ``round(s·side / multiple) · multiple``.
    """
    if height <= 0 or width <= 0:
        raise ValueError(f"image size must be positive, got {height}×{width}")
    s_h, s_w = prep.height / height, prep.width / width
    lower = prep.keep_aspect_ratio and prep.fit == "lower_bound"
    if prep.keep_aspect_ratio:
        if prep.fit == "lower_bound":
            s_h = s_w = max(s_h, s_w)
        elif abs(1 - s_w) < abs(1 - s_h):
            s_h = s_w
        else:
            s_w = s_h
    return (_round_to_multiple(s_h * height, prep.multiple, prep.height if lower else 0.0),
            _round_to_multiple(s_w * width, prep.multiple, prep.width if lower else 0.0))


def zoe_padding(height: int, width: int) -> tuple[int, int]:
    """ZoeDepth's reflect padding ``(int(√(H/2)·3), int(√(W/2)·3))`` (rows, columns on each side)."""
    return int(math.sqrt(height / 2) * 3), int(math.sqrt(width / 2) * 3)


def preprocess_image(image: torch.Tensor, prep: Preprocess) -> tuple[torch.Tensor, tuple[int, int]]:
    """Raw RGB ``[B,3,H,W]`` in [0, 1] → ``(pixel_values [B,3,h,w], (pad_h, pad_w))`` as the image processor."""
    if image.ndim != 4 or image.shape[1] != 3:
        raise ValueError(f"preprocess_image expects [B,3,H,W] RGB, got shape {tuple(image.shape)}")
    x = image
    pad = (0, 0)
    if prep.pad:
        H, W = x.shape[-2:]
        pad = zoe_padding(H, W)
        if pad[0] >= H or pad[1] >= W:
            raise ValueError(f"image {H}×{W} is too small for ZoeDepth's reflect padding {pad} (needs at least 8×8)")
        x = F.pad(x, (pad[1], pad[1], pad[0], pad[0]), mode="reflect")
    size = processor_size(x.shape[-2], x.shape[-1], prep)
    if size != tuple(x.shape[-2:]):
        x = F.interpolate(x, size=size, mode=prep.resample, align_corners=prep.align_corners,
                          antialias=prep.antialias)
    if prep.clamp:
        x = x.clamp(0.0, 1.0)
    mean = torch.tensor(prep.mean, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(prep.std, dtype=x.dtype, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std, pad


def postprocess_depth(raw: torch.Tensor, size: tuple[int, int], pad: tuple[int, int] = (0, 0)) -> torch.Tensor:
    """Head output ``[B,1,h,w]`` → ``[B,1,H,W]``: bicubic to the (padded) input size, padding cropped."""
    H, W = size
    ph, pw = pad
    full = (H + 2 * ph, W + 2 * pw)
    out = raw if tuple(raw.shape[-2:]) == full else F.interpolate(raw, size=full, mode="bicubic", align_corners=False)
    return out[..., ph:ph + H, pw:pw + W]


def preprocess_from_processor_config(cfg: dict[str, Any], base: Preprocess, family: str,
                                     where: str = PREPROCESSOR_NAME) -> Preprocess:
    """Read the fields of a transformers ``preprocessor_config.json`` that change the pixels into ``base``."""
    over: dict[str, Any] = {}
    size = cfg.get("size")
    if isinstance(size, int):
        over["height"] = over["width"] = size
    elif isinstance(size, dict) and "height" in size and "width" in size:
        over["height"], over["width"] = size["height"], size["width"]
    elif size is not None:
        raise ValueError(f"{where}: size {size!r} is not supported (expected an int or {{height, width}})")
    if "resample" in cfg and cfg["resample"] is not None:
        if cfg["resample"] not in _PIL_RESAMPLE:
            raise ValueError(f"{where}: resample {cfg['resample']!r} is not supported "
                             f"(2 = bilinear, 3 = bicubic)")
        over["resample"] = _PIL_RESAMPLE[cfg["resample"]]
    if cfg.get("keep_aspect_ratio") is not None:
        over["keep_aspect_ratio"] = bool(cfg["keep_aspect_ratio"])
    if cfg.get("ensure_multiple_of") is not None:
        over["multiple"] = float(cfg["ensure_multiple_of"])
    if cfg.get("do_normalize", True):
        if cfg.get("image_mean") is not None:
            over["mean"] = cfg["image_mean"]
        if cfg.get("image_std") is not None:
            over["std"] = cfg["image_std"]
    else:
        over["mean"], over["std"] = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
    if cfg.get("do_resize") is False:
        raise ValueError(f"{where}: do_resize=false is not supported (the network needs its patch-aligned size)")
    if "do_pad" in cfg:
        if family == "zoedepth":
            over["pad"] = bool(cfg["do_pad"])
        elif cfg["do_pad"]:
            raise ValueError(f"{where}: do_pad (centre padding to size_divisor) is not supported for {family}")
    return base.updated(over, where)
