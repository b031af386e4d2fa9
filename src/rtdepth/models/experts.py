"""Foundation depth experts through ``transformers``: Depth Anything V2 (relative and metric heads), ZoeDepth
and DPT, behind the :class:`~rtdepth.models.base.DepthModel` interface.

Contract (as every rtdepth model): ``forward(image)`` takes raw RGB in [0, 1], ``[B,3,H,W]``, and returns
``[B,1,H,W]`` (``output_stride = 1``). The image processor's resizing and normalisation run **inside**
``forward``, in torch, so a batch of tensors goes through without PIL:

* Depth Anything V2 (``DPTImageProcessor`` as configured on the hub): keep the aspect ratio, scale "as
  little as possible" towards 518×518 (the factor closest to 1), round each side to a multiple of 14, bicubic
  (PIL-style antialiased, as the processor resizes 8-bit images, then clamped to [0, 1]), ImageNet mean/std.
  ``preprocess={"fit": "lower_bound", "antialias": False, "clamp": False}`` gives the DA-V2 reference code's
  ``infer_image`` instead: both sides ≥ 518 (scale = the larger factor, sides below 518 rounded up), OpenCV-style
  bicubic (a = −0.75) on the float image.
  The two agree whenever the larger scale factor is also the one closer to 1 (images of 518 px or more on both
  sides, VGA 480×640, KITTI 375×1242); they differ on small images, which the reference upsamples further.
* ZoeDepth (``ZoeDepthImageProcessor``): reflect-pad by ``int(√(H/2)·3)`` rows and ``int(√(W/2)·3)`` columns,
  keep the aspect ratio towards 384×512, multiple of 32 (the hub's ``ensure_multiple_of``; the class default
  1/32 is overridden by every published ``preprocessor_config.json``), bilinear with ``align_corners=True``,
  mean = std = 0.5. The output is resized to the padded size and the padding cropped, as in
  ``post_process_depth_estimation``. ZoeDepth-NK routes the whole batch through one head (the domain vote is
  summed over the batch, as in the reference).
* DPT (``DPTImageProcessor`` defaults): 384×384 without keeping the aspect ratio, bicubic (antialiased,
  clamped), mean = std = 0.5.

A local weights folder's ``preprocessor_config.json`` (size, resample, keep_aspect_ratio, ensure_multiple_of,
mean/std, do_pad) overrides these defaults; ``preprocess={...}`` overrides both. The prediction is resized back
to ``H×W`` bicubically (``align_corners=False``), as the processors' ``post_process_depth_estimation`` does.

Output kinds
------------
``output_kind = "metric"`` (Depth Anything V2 metric heads, ZoeDepth): metres, clamped to
``[min_depth, max_depth]`` (from the checkpoint: DA-V2 ``max_depth`` 20 indoor / 80 outdoor, ZoeDepth's bin
ranges). ``output_kind = "relative_inverse"`` (Depth Anything V2 relative, DPT/MiDaS): ``forward`` returns the
head's raw output — affine-invariant inverse depth, ≥ 0 — *not* ``DepthModel``'s sigmoid mapping, which would be
wrong for it; ``min_depth``/``max_depth`` are then only the placeholders ``DepthModel`` requires (no clamp).

Refinement plug-ins
-------------------
``refine=["seu"]``: metric experts apply :func:`~rtdepth.models.refine.seu` to the depth (then clamp). SEU's
foreground prior assumes *depth* (near = small). For ``relative_inverse`` outputs v (near = large) it is applied
through the order-reversing affine map d = −v, i.e.
``v̂ = −SEU(−v) = v + β·(max v − min v)·M ⊙ (1 − N(v))`` with ``M = 1[N(v) > τ]``: the same Eqs. 6–8 on a map whose depth order is the true one, without inverting an
affine-invariant map (1/v is not depth when the shift is unknown). ``refine=["simam"]`` inserts NoEffectSimAM on
the feature the DPT-style head reads (Depth Anything, DPT; RASE-Net's own setting) through a forward pre-hook;
ZoeDepth refuses it (its metric head reads every decoder level, there is no single pre-head feature).

Loading
-------
``create_model("depth_anything_v2_small")`` loads the official hub weights (needs internet or the Hugging Face
cache); ``weights="path/to/folder"`` a local copy (``config.json``, ``model.safetensors`` or
``pytorch_model.bin``, ``preprocessor_config.json``); a missing folder or an offline hub gives an error saying where
to put them. ``weights=None`` builds the architecture with random weights (latency and MACs do not depend on
weight values): from ``hf_config`` (a transformers config dict), from a tiny test configuration (``tiny=True``),
or from the published architecture (parameter counts checked: DA-V2 S/B/L 24.8 M / 97.5 M / 335.3 M, DPT-Large
343.0 M, DPT-Hybrid 122.4 M, ZoeDepth-NK 345.1 M). After construction the expert resolves its configuration
(``resolved_config``): the full transformers config dict and the preprocessing are stored in ``model_config``, so
``save_pretrained`` / ``load_model`` rebuild it offline. ``transformers`` is an optional extra
(``pip install rtdepth[hf]``); it is imported only when an expert is built.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .base import IMAGENET_MEAN, IMAGENET_STD, DepthModel
from .registry import register_model

DEFAULT = "default"
"""``weights="default"``: the variant's official hub id."""

HALF = (0.5, 0.5, 0.5)
PREPROCESSOR_NAME = "preprocessor_config.json"
WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin",
                "pytorch_model.bin.index.json")
FIT_CHOICES = ("minimal", "lower_bound")
RESAMPLE_CHOICES = ("bicubic", "bilinear")
_PIL_RESAMPLE = {2: "bilinear", 3: "bicubic"}  # PIL.Image.Resampling codes used in preprocessor configs
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


def require_transformers():
    """Import ``transformers`` or fail with the install hint."""
    try:
        import transformers
    except ImportError as err:
        raise ImportError("rtdepth foundation experts (Depth Anything V2, ZoeDepth, DPT) need the optional "
                          "'transformers' package: pip install rtdepth[hf]") from err
    return transformers


# --- preprocessing: the image processors' resize and normalisation, in torch ---------------------------------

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


# --- the families and their variants -----------------------------------------------------------------------

@dataclass(frozen=True)
class ExpertFamily:
    """A transformers model family: classes, default preprocessing, where NoEffectSimAM goes."""

    model_type: str
    model_class: str
    config_class: str
    preprocess: Preprocess
    simam: bool


FAMILIES = {
    "depth_anything": ExpertFamily(
        "depth_anything", "DepthAnythingForDepthEstimation", "DepthAnythingConfig",
        Preprocess(518, 518, keep_aspect_ratio=True, multiple=14, resample="bicubic", antialias=True,
                   align_corners=False, clamp=True, mean=IMAGENET_MEAN, std=IMAGENET_STD), simam=True),
    "zoedepth": ExpertFamily(
        "zoedepth", "ZoeDepthForDepthEstimation", "ZoeDepthConfig",
        Preprocess(384, 512, keep_aspect_ratio=True, multiple=32, resample="bilinear", antialias=False,
                   align_corners=True, clamp=False, mean=HALF, std=HALF, pad=True), simam=False),
    "dpt": ExpertFamily(
        "dpt", "DPTForDepthEstimation", "DPTConfig",
        Preprocess(384, 384, keep_aspect_ratio=False, multiple=1, resample="bicubic", antialias=True,
                   align_corners=False, clamp=True, mean=HALF, std=HALF), simam=True),
}


@dataclass(frozen=True)
class ExpertVariant:
    """One registered expert: its family, official hub id, output kind and published architecture."""

    name: str
    family: str
    hub_id: str
    output_kind: str
    arch: str          # "small" | "base" | "large" | "nyu" | "kitti" | "nyu_kitti" | "hybrid"
    max_depth: float | None = None  # DA-V2 metric heads
    paper: str = ""


_DA = "Depth Anything V2 (Yang et al., NeurIPS 2024)"
_DA_METRIC = "Depth Anything V2 metric head, fine-tuned on {} (Yang et al., NeurIPS 2024)"
VARIANTS: dict[str, ExpertVariant] = {v.name: v for v in [
    *[ExpertVariant(f"depth_anything_v2_{s}", "depth_anything", f"depth-anything/Depth-Anything-V2-{s.title()}-hf",
                    "relative_inverse", s, paper=f"{_DA}, ViT-{s[0].upper()} DINOv2 encoder, relative inverse depth")
      for s in ("small", "base", "large")],
    *[ExpertVariant(f"depth_anything_v2_metric_{scene}_{s}", "depth_anything",
                    f"depth-anything/Depth-Anything-V2-Metric-{scene.title()}-{s.title()}-hf", "metric", s,
                    max_depth=md, paper=_DA_METRIC.format(data) + f", ViT-{s[0].upper()}, 0–{md:g} m")
      for scene, md, data in (("indoor", 20.0, "Hypersim"), ("outdoor", 80.0, "Virtual KITTI 2"))
      for s in ("small", "base", "large")],
    ExpertVariant("zoedepth_nyu_kitti", "zoedepth", "Intel/zoedepth-nyu-kitti", "metric", "nyu_kitti",
                  paper="ZoeDepth ZoeD-NK (Bhat et al., 2023): BEiT-L MiDaS + metric bins, NYU and KITTI heads"),
    ExpertVariant("zoedepth_nyu", "zoedepth", "Intel/zoedepth-nyu", "metric", "nyu",
                  paper="ZoeDepth ZoeD-N (Bhat et al., 2023): BEiT-L MiDaS + metric bins, NYU (0–10 m)"),
    ExpertVariant("zoedepth_kitti", "zoedepth", "Intel/zoedepth-kitti", "metric", "kitti",
                  paper="ZoeDepth ZoeD-K (Bhat et al., 2023): BEiT-L MiDaS + metric bins, KITTI (0–80 m)"),
    ExpertVariant("dpt_large", "dpt", "Intel/dpt-large", "relative_inverse", "large",
                  paper="DPT-Large (Ranftl et al., ICCV 2021): ViT-L/16, MiDaS 3.0 relative inverse depth"),
    ExpertVariant("dpt_hybrid", "dpt", "Intel/dpt-hybrid-midas", "relative_inverse", "hybrid",
                  paper="DPT-Hybrid (Ranftl et al., ICCV 2021): ResNet-50 + ViT-B/16, MiDaS 3.0 relative "
                        "inverse depth"),
]}

_DINOV2 = {  # hidden, layers, heads, out_indices (1-based stages), neck sizes, fusion size
    "small": (384, 12, 6, [3, 6, 9, 12], [48, 96, 192, 384], 64),
    "base": (768, 12, 12, [3, 6, 9, 12], [96, 192, 384, 768], 128),
    "large": (1024, 24, 16, [5, 12, 18, 24], [256, 512, 1024, 1024], 256),
}
_ZOE_BINS = {"nyu": {"name": "nyu", "n_bins": 64, "min_depth": 1e-3, "max_depth": 10.0},
             "kitti": {"name": "kitti", "n_bins": 64, "min_depth": 1e-3, "max_depth": 80.0}}


def reference_hf_config(name: str) -> dict[str, Any]:
    """The published architecture of variant ``name`` as a transformers config dict (random weights).

    Reconstructed from the papers' reference code and the transformers conversion scripts; the parameter counts
    match the published ones (see the module docstring). A loaded checkpoint always uses its own config.json.
    """
    v = _variant(name)
    if v.family == "depth_anything":
        hidden, layers, heads, out_idx, neck, fusion = _DINOV2[v.arch]
        cfg: dict[str, Any] = {
            "backbone_config": {"model_type": "dinov2", "hidden_size": hidden, "num_hidden_layers": layers,
                                "num_attention_heads": heads, "patch_size": 14, "image_size": 518,
                                "out_indices": out_idx, "reshape_hidden_states": False},
            "patch_size": 14, "reassemble_hidden_size": hidden, "reassemble_factors": [4, 2, 1, 0.5],
            "neck_hidden_sizes": neck, "fusion_hidden_size": fusion, "head_hidden_size": 32,
            "depth_estimation_type": "metric" if v.output_kind == "metric" else "relative",
            "max_depth": int(v.max_depth) if v.max_depth is not None else 1,  # typed int in transformers
        }
    elif v.family == "zoedepth":
        bins = [_ZOE_BINS["nyu"], _ZOE_BINS["kitti"]] if v.arch == "nyu_kitti" else [_ZOE_BINS[v.arch]]
        nk = v.arch == "nyu_kitti"
        cfg = {
            "backbone_config": {"model_type": "beit", "image_size": 384, "num_hidden_layers": 24, "hidden_size": 1024,
                                "intermediate_size": 4096, "num_attention_heads": 16,
                                "use_relative_position_bias": True, "reshape_hidden_states": False,
                                "out_features": ["stage6", "stage12", "stage18", "stage24"]},
            "neck_hidden_sizes": [256, 512, 1024, 1024], "bin_configurations": [dict(b) for b in bins],
            "bin_centers_type": "normed" if v.arch == "kitti" else "softplus",
            "num_patch_transformer_layers": 4 if nk else None,
            "patch_transformer_hidden_size": 128 if nk else None,
            "patch_transformer_intermediate_size": 1024 if nk else None,
            "patch_transformer_num_attention_heads": 4 if nk else None,
        }
    elif v.arch == "large":
        cfg = {"hidden_size": 1024, "num_hidden_layers": 24, "num_attention_heads": 16, "intermediate_size": 4096,
               "image_size": 384, "patch_size": 16, "backbone_out_indices": [5, 11, 17, 23],
               "neck_hidden_sizes": [256, 512, 1024, 1024], "fusion_hidden_size": 256, "readout_type": "project"}
    else:  # DPT-Hybrid: BiT-R50 stem + ViT-B/16
        cfg = {"is_hybrid": True, "hidden_size": 768, "num_hidden_layers": 12, "num_attention_heads": 12,
               "intermediate_size": 3072, "image_size": 384, "patch_size": 16, "backbone_out_indices": [2, 5, 8, 11],
               "neck_hidden_sizes": [256, 512, 768, 768], "reassemble_factors": [1, 1, 1, 0.5],
               "backbone_featmap_shape": [1, 1024, 24, 24], "neck_ignore_stages": [0, 1],
               "fusion_hidden_size": 256, "readout_type": "project",
               "backbone_config": {"model_type": "bit", "global_padding": "same", "layer_type": "bottleneck",
                                   "depths": [3, 4, 9], "out_features": ["stage1", "stage2", "stage3"],
                                   "embedding_dynamic_padding": True}}
    cfg["model_type"] = v.family
    return cfg


def tiny_hf_config(name: str) -> dict[str, Any]:
    """A tiny random configuration of variant ``name``'s family (same topology, widths of 8–32; ~0.1–0.5 M
    parameters): for tests."""
    v = _variant(name)
    if v.family == "depth_anything":
        cfg: dict[str, Any] = {
            "backbone_config": {"model_type": "dinov2", "hidden_size": 32, "num_hidden_layers": 4,
                                "num_attention_heads": 2, "intermediate_size": 64, "patch_size": 14,
                                "image_size": 518, "out_indices": [1, 2, 3, 4], "reshape_hidden_states": False},
            "patch_size": 14, "reassemble_hidden_size": 32, "neck_hidden_sizes": [8, 16, 32, 32],
            "fusion_hidden_size": 16, "head_hidden_size": 8,
            "depth_estimation_type": "metric" if v.output_kind == "metric" else "relative",
            "max_depth": int(v.max_depth) if v.max_depth is not None else 1,  # typed int in transformers
        }
    elif v.family == "zoedepth":
        bins = [_ZOE_BINS["nyu"], _ZOE_BINS["kitti"]] if v.arch == "nyu_kitti" else [_ZOE_BINS[v.arch]]
        cfg = {
            "backbone_config": {"model_type": "beit", "hidden_size": 32, "num_hidden_layers": 4,
                                "num_attention_heads": 2, "intermediate_size": 64, "image_size": 384,
                                "patch_size": 16, "use_relative_position_bias": True,
                                "reshape_hidden_states": False,
                                "out_features": ["stage1", "stage2", "stage3", "stage4"]},
            "neck_hidden_sizes": [8, 16, 32, 32], "fusion_hidden_size": 16, "bottleneck_features": 16,
            "num_relative_features": 8, "bin_embedding_dim": 8,
            "bin_configurations": [dict(b, n_bins=8) for b in bins],
            "bin_centers_type": "normed" if v.arch == "kitti" else "softplus",
        }
        if len(bins) > 1:  # the domain classifier's input width is fixed at 128 in transformers
            cfg.update(num_patch_transformer_layers=4, patch_transformer_hidden_size=128,
                       patch_transformer_intermediate_size=32, patch_transformer_num_attention_heads=2)
    elif v.arch == "large":
        cfg = {"hidden_size": 32, "num_hidden_layers": 4, "num_attention_heads": 2, "intermediate_size": 64,
               "image_size": 384, "patch_size": 16, "backbone_out_indices": [0, 1, 2, 3],
               "neck_hidden_sizes": [8, 16, 32, 32], "fusion_hidden_size": 16}
    else:
        cfg = {"is_hybrid": True, "hidden_size": 32, "num_hidden_layers": 4, "num_attention_heads": 2,
               "intermediate_size": 64, "image_size": 384, "patch_size": 16, "backbone_out_indices": [0, 1, 2, 3],
               "neck_hidden_sizes": [8, 16, 32, 32], "reassemble_factors": [1, 1, 1, 0.5],
               "backbone_featmap_shape": [1, 32, 24, 24], "neck_ignore_stages": [0, 1], "fusion_hidden_size": 16,
               "backbone_config": {"model_type": "bit", "global_padding": "same", "layer_type": "bottleneck",
                                   "depths": [1, 1, 1], "hidden_sizes": [8, 16, 32], "embedding_size": 8,
                                   "num_groups": 2, "out_features": ["stage1", "stage2", "stage3"],
                                   "embedding_dynamic_padding": True}}
    # a wider random init than transformers' 0.02, so that random outputs vary over the image (tests compare them)
    std = 0.15 if v.family == "zoedepth" else 0.1
    cfg["initializer_range"] = std
    cfg.get("backbone_config", {})["initializer_range"] = std
    cfg["model_type"] = v.family
    return cfg


def _variant(name: str) -> ExpertVariant:
    if name not in VARIANTS:
        raise KeyError(f"unknown expert {name!r}; experts: {sorted(VARIANTS)}")
    return VARIANTS[name]


# --- the expert module -------------------------------------------------------------------------------------

class HFDepthExpert(DepthModel):
    """A transformers depth model behind the ``DepthModel`` contract (preprocessing inside ``forward``)."""

    def __init__(self, hf_model: nn.Module, *, family: str, output_kind: str, prep: Preprocess,
                 min_depth: float, max_depth: float, refine: Sequence[str] = (), seu_tau: float = 0.5,
                 seu_beta: float = 0.3, source: str | None = None) -> None:
        if output_kind not in ("metric", "relative_inverse"):
            raise ValueError(f"output_kind must be 'metric' or 'relative_inverse', got {output_kind!r}")
        super().__init__(input_size=(prep.height, prep.width), output_stride=1, min_depth=min_depth,
                         max_depth=max_depth, refine=refine, seu_tau=seu_tau, seu_beta=seu_beta,
                         mean=prep.mean, std=prep.std)
        self.hf = hf_model
        self.family = family
        self.output_kind = output_kind
        self.prep = prep
        self.source = source
        if "simam" in self.refine:
            if not FAMILIES[family].simam:
                raise ValueError(f"refine=['simam'] is not supported for {family}: its metric head reads every "
                                 f"decoder level, there is no single pre-head feature (use refine=['seu'])")
            cfg = hf_model.config
            self.init_pre_head(int(cfg.fusion_hidden_size))
            self._head_index = int(cfg.head_in_index)
            hf_model.head.register_forward_pre_hook(self._simam_hook, with_kwargs=True)

    def _simam_hook(self, module: nn.Module, args: tuple, kwargs: dict) -> tuple[tuple, dict]:
        """Apply NoEffectSimAM to the one feature map the DPT-style head reads (``head_in_index``)."""
        feats = list(args[0] if args else kwargs.pop("hidden_states"))
        feats[self._head_index] = self.pre_head(feats[self._head_index])
        return (feats, *args[1:]), kwargs

    def preprocess(self, image: torch.Tensor) -> torch.Tensor:
        """Raw RGB ``[B,3,H,W]`` in [0, 1] → the network's normalised ``pixel_values`` (as the processor)."""
        self.check_input(image)
        return preprocess_image(image, self.prep)[0]

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Preprocessed ``pixel_values`` → the head's raw output ``[B,1,h,w]`` (metres or relative inverse depth)."""
        return self.hf(pixel_values=x).predicted_depth.unsqueeze(1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Raw RGB ``[B,3,H,W]`` → ``[B,1,H,W]``: metres in [min_depth, max_depth], or relative inverse
        depth ≥ 0."""
        self.check_input(image)
        pixels, pad = preprocess_image(image, self.prep)
        out = postprocess_depth(self.forward_logits(pixels), tuple(image.shape[-2:]), pad)
        if self.output_kind == "metric":
            out = out.clamp(self.min_depth, self.max_depth)
            if self.post is not None:
                out = self.post(out).clamp(self.min_depth, self.max_depth)
        else:
            out = out.clamp_min(0.0)  # bicubic overshoot below the head's ReLU
            if self.post is not None:
                out = -self.post(-out)  # SEU in depth order, see the module docstring
        return out

    @torch.no_grad()
    def predict(self, image: torch.Tensor, resize_input: bool = False) -> torch.Tensor:
        """As :meth:`DepthModel.predict`, but the input is not pre-resized by default: ``forward`` already resizes
        it as the expert's processor does (keeping the aspect ratio where the processor does)."""
        return super().predict(image, resize_input=resize_input)

    def resolved_config(self, config: dict[str, Any]) -> dict[str, Any]:
        """The registry hook: ``create_model``'s kwargs made self-contained — the full transformers config and
        the preprocessing instead of a weights path or hub id — so that ``load_model`` rebuilds offline."""
        cfg = dict(config)
        cfg["weights"] = None
        cfg.pop("tiny", None)
        cfg["hf_config"] = _json_safe(self.hf.config.to_dict())
        cfg["preprocess"] = self.prep.to_dict()
        return cfg

    def config_dict(self) -> dict[str, Any]:
        d = super().config_dict()
        d["hf_source"] = self.source
        return d

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, family={self.family}, output_kind={self.output_kind}, source={self.source}"


def _json_safe(obj: Any) -> Any:
    """A JSON round trip (int dict keys become strings, as transformers' own config.json)."""
    return json.loads(json.dumps(obj, default=str))


def _missing_weights_error(name: str, source: str, reason: str) -> FileNotFoundError:
    v = VARIANTS[name]
    offline = os.environ.get("HF_HUB_OFFLINE", "") not in ("", "0", "false", "False")
    hub = (f"HF_HUB_OFFLINE={os.environ['HF_HUB_OFFLINE']} is set, so the hub is not contacted (unset it on a "
           f"machine with internet to download {v.hub_id!r})" if offline else
           f"with internet access, weights={v.hub_id!r} (the default) downloads them into the Hugging Face cache")
    folder = f"weights/{v.hub_id.split('/')[-1]}"
    return FileNotFoundError(
        f"{name}: no weights at {source!r} ({reason}). Put the Hugging Face files in a local folder — "
        f"config.json, model.safetensors (or pytorch_model.bin) and preprocessor_config.json, the layout "
        f"from_pretrained expects — e.g. `huggingface-cli download {v.hub_id} --local-dir {folder}` on a machine "
        f"with internet, then create_model({name!r}, weights={folder!r}). {hub}. For random weights (tests, "
        f"latency) pass weights=None, optionally with hf_config={{...}} or tiny=True.")


def _load_pretrained(name: str, source: str) -> tuple[nn.Module, dict[str, Any] | None, str]:
    """``(hf_model, preprocessor_config or None, source)`` from a local folder or a hub id."""
    tf = require_transformers()
    v = VARIANTS[name]
    fam = FAMILIES[v.family]
    config_cls, model_cls = getattr(tf, fam.config_class), getattr(tf, fam.model_class)
    path = Path(source).expanduser()
    if path.is_dir():
        if not (path / "config.json").is_file():
            raise _missing_weights_error(name, source, f"the folder {path} has no config.json")
        if not any((path / f).is_file() for f in WEIGHT_FILES):
            raise _missing_weights_error(name, source, f"the folder {path} has none of {list(WEIGHT_FILES)}")
        where = str(path / "config.json")
    elif path.exists():
        raise _missing_weights_error(name, source, f"{path} is a file, not a folder")
    elif not _HUB_ID.match(source) or source.startswith("."):
        raise _missing_weights_error(name, source, "no such folder")
    else:
        where = f"hub:{source}"
    location = str(path) if path.is_dir() else source
    try:  # the raw config.json first: from_pretrained would silently convert another model_type
        raw, _ = config_cls.get_config_dict(location)
    except (OSError, ValueError) as err:
        if path.is_dir():
            raise ValueError(f"{where}: cannot read the transformers config ({err})") from err
        raise _missing_weights_error(name, source, f"no such folder, and the hub id could not be resolved: "
                                                   f"{type(err).__name__}: {str(err).splitlines()[0]}") from err
    _check_hf_config(name, raw, where)
    try:
        hf_model, info = model_cls.from_pretrained(location, dtype=torch.float32, output_loading_info=True)
    except (OSError, ValueError, RuntimeError) as err:
        raise ValueError(f"{where}: cannot load {fam.model_class} weights ({str(err).splitlines()[0]})") from err
    missing = sorted(info.get("missing_keys") or [])
    mismatched = info.get("mismatched_keys") or []
    if missing or mismatched:
        raise ValueError(f"{where}: the weights do not fit the config: missing {missing[:5]}, "
                         f"mismatched {[m[0] if isinstance(m, tuple) else m for m in list(mismatched)[:5]]}")
    return hf_model, _read_processor_config(path if path.is_dir() else None, source), source


def _read_processor_config(path: Path | None, source: str) -> dict[str, Any] | None:
    """The folder's (or the cached hub repo's) ``preprocessor_config.json``, or None when there is none."""
    if path is not None:
        file = path / PREPROCESSOR_NAME
        if not file.is_file():
            return None
    else:
        try:
            from huggingface_hub import hf_hub_download

            file = Path(hf_hub_download(source, PREPROCESSOR_NAME))
        except Exception:  # offline / not in the repo: the variant's documented defaults apply
            return None
    try:
        cfg = json.loads(file.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{file}: not valid JSON ({err})") from err
    if not isinstance(cfg, dict):
        raise ValueError(f"{file}: expected a JSON object")
    return cfg


def _check_hf_config(name: str, cfg: dict[str, Any], where: str) -> None:
    """The config must be of the variant's family and, for Depth Anything, of its head type."""
    v = VARIANTS[name]
    model_type = cfg.get("model_type", v.family)
    if model_type != v.family:
        raise ValueError(f"{where}: a {model_type!r} configuration cannot build {name!r} "
                         f"(needs model_type {v.family!r})")
    if v.family == "depth_anything":
        kind = cfg.get("depth_estimation_type", "relative")
        want = "metric" if v.output_kind == "metric" else "relative"
        if kind != want:
            other = [n for n, o in VARIANTS.items() if o.family == v.family and o.output_kind != v.output_kind]
            raise ValueError(f"{where}: depth_estimation_type={kind!r} but {name!r} is a {want} model; "
                             f"use one of {other[:3]}…")


def _build_hf(name: str, hf_config: dict[str, Any], where: str) -> nn.Module:
    tf = require_transformers()
    if not isinstance(hf_config, dict):
        raise TypeError(f"{where}: hf_config must be a dict (a transformers config), got {type(hf_config).__name__}")
    _check_hf_config(name, hf_config, where)
    fam = FAMILIES[VARIANTS[name].family]
    try:
        cfg = getattr(tf, fam.config_class).from_dict(copy.deepcopy(hf_config))
    except (TypeError, ValueError) as err:  # transformers' strict config validation
        raise ValueError(f"{where}: not a valid {fam.config_class} ({err})") from err
    return getattr(tf, fam.model_class)(cfg).float()


def create_expert(name: str, *, weights: str | None = DEFAULT, hf_config: dict[str, Any] | None = None,
                  tiny: bool = False, preprocess: dict[str, Any] | None = None, refine: Sequence[str] = (),
                  seu_tau: float = 0.5, seu_beta: float = 0.3, min_depth: float | None = None,
                  max_depth: float | None = None) -> HFDepthExpert:
    """Build expert ``name`` (the entry points' shared body; see the module docstring for the options)."""
    v = _variant(name)
    fam = FAMILIES[v.family]
    random_init = hf_config is not None or tiny
    if random_init and weights not in (None, DEFAULT):
        raise ValueError(f"{name}: give either weights={weights!r} or hf_config/tiny (random weights), not both")
    processor_cfg = None
    if random_init or weights is None:
        if hf_config is not None and tiny:
            raise ValueError(f"{name}: give hf_config or tiny=True, not both")
        cfg = hf_config if hf_config is not None else tiny_hf_config(name) if tiny else reference_hf_config(name)
        hf_model = _build_hf(name, cfg, f"{name}: hf_config")
        source = None
    else:
        if not isinstance(weights, (str, os.PathLike)):
            raise TypeError(f"{name}: weights must be a folder, a hub id or None, got {type(weights).__name__}")
        weights = str(weights)
        hf_model, processor_cfg, source = _load_pretrained(name, v.hub_id if weights == DEFAULT else weights)
    prep = fam.preprocess
    if processor_cfg is not None:
        prep = preprocess_from_processor_config(processor_cfg, prep, v.family, f"{source}/{PREPROCESSOR_NAME}")
    prep = prep.updated(preprocess, f"{name}: preprocess")
    lo, hi = _depth_range(v, hf_model.config)
    return HFDepthExpert(hf_model, family=v.family, output_kind=v.output_kind, prep=prep,
                         min_depth=lo if min_depth is None else min_depth,
                         max_depth=hi if max_depth is None else max_depth,
                         refine=refine, seu_tau=seu_tau, seu_beta=seu_beta, source=source)


def _depth_range(v: ExpertVariant, cfg: Any) -> tuple[float, float]:
    """Metric experts: the checkpoint's range; relative ones: DepthModel's required placeholders (unused)."""
    if v.output_kind != "metric":
        return 1e-3, 1e3
    if v.family == "depth_anything":
        return 1e-3, float(cfg.max_depth)
    bins = cfg.bin_configurations
    return float(min(b["min_depth"] for b in bins)), float(max(b["max_depth"] for b in bins))


# --- entry points (one per published checkpoint) ------------------------------------------------------------
# Options of every expert: weights ("default" = the hub id, a local folder, another hub id, or None = random),
# hf_config (dict), tiny, preprocess (dict of Preprocess fields), refine, seu_tau, seu_beta, min_depth, max_depth.

@register_model(tags=("expert",))
def depth_anything_v2_small(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
                            seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 ViT-S, relative inverse depth (``depth-anything/Depth-Anything-V2-Small-hf``)."""
    return create_expert("depth_anything_v2_small", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_base(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
                           seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 ViT-B, relative inverse depth (``depth-anything/Depth-Anything-V2-Base-hf``)."""
    return create_expert("depth_anything_v2_base", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_large(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
                            seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 ViT-L, relative inverse depth (``depth-anything/Depth-Anything-V2-Large-hf``)."""
    return create_expert("depth_anything_v2_large", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_metric_indoor_small(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(),
                                          seu_tau=0.5, seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 metric, indoor (Hypersim, 20 m), ViT-S."""
    return create_expert("depth_anything_v2_metric_indoor_small", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_metric_indoor_base(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(),
                                         seu_tau=0.5, seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 metric, indoor (Hypersim, 20 m), ViT-B."""
    return create_expert("depth_anything_v2_metric_indoor_base", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_metric_indoor_large(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(),
                                          seu_tau=0.5, seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 metric, indoor (Hypersim, 20 m), ViT-L."""
    return create_expert("depth_anything_v2_metric_indoor_large", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_metric_outdoor_small(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(),
                                           seu_tau=0.5, seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 metric, outdoor (Virtual KITTI 2, 80 m), ViT-S."""
    return create_expert("depth_anything_v2_metric_outdoor_small", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_metric_outdoor_base(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(),
                                          seu_tau=0.5, seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 metric, outdoor (Virtual KITTI 2, 80 m), ViT-B."""
    return create_expert("depth_anything_v2_metric_outdoor_base", **_opts(locals()))


@register_model(tags=("expert",))
def depth_anything_v2_metric_outdoor_large(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(),
                                           seu_tau=0.5, seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """Depth Anything V2 metric, outdoor (Virtual KITTI 2, 80 m), ViT-L."""
    return create_expert("depth_anything_v2_metric_outdoor_large", **_opts(locals()))


@register_model(tags=("expert",))
def zoedepth_nyu_kitti(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
                       seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """ZoeDepth ZoeD-NK, metric, NYU + KITTI heads (``Intel/zoedepth-nyu-kitti``)."""
    return create_expert("zoedepth_nyu_kitti", **_opts(locals()))


@register_model(tags=("expert",))
def zoedepth_nyu(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
                 seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """ZoeDepth ZoeD-N, metric, NYU head (``Intel/zoedepth-nyu``)."""
    return create_expert("zoedepth_nyu", **_opts(locals()))


@register_model(tags=("expert",))
def zoedepth_kitti(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
                   seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """ZoeDepth ZoeD-K, metric, KITTI head (``Intel/zoedepth-kitti``)."""
    return create_expert("zoedepth_kitti", **_opts(locals()))


@register_model(tags=("expert",))
def dpt_large(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
              seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """DPT-Large (MiDaS 3.0), relative inverse depth (``Intel/dpt-large``)."""
    return create_expert("dpt_large", **_opts(locals()))


@register_model(tags=("expert",))
def dpt_hybrid(weights=DEFAULT, hf_config=None, tiny=False, preprocess=None, refine=(), seu_tau=0.5,
               seu_beta=0.3, min_depth=None, max_depth=None) -> HFDepthExpert:
    """DPT-Hybrid (MiDaS 3.0), relative inverse depth (``Intel/dpt-hybrid-midas``)."""
    return create_expert("dpt_hybrid", **_opts(locals()))


def _opts(local_vars: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in local_vars.items() if not k.startswith("_")}


__all__ = ["DEFAULT", "FAMILIES", "VARIANTS", "ExpertFamily", "ExpertVariant", "HFDepthExpert", "Preprocess",
           "create_expert", "postprocess_depth", "preprocess_from_processor_config", "preprocess_image",
           "processor_size", "reference_hf_config", "require_transformers", "tiny_hf_config", "zoe_padding"]
