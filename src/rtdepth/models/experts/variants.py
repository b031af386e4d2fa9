"""The experts' architecture tables: transformers families, the published variants (hub id, output kind,
architecture) and their reference configurations (random weights with the published parameter counts)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..base import IMAGENET_MEAN, IMAGENET_STD
from .preprocess import HALF, Preprocess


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

DINOV2 = {  # hidden, layers, heads, out_indices (1-based stages), neck sizes, fusion size
    "small": (384, 12, 6, [3, 6, 9, 12], [48, 96, 192, 384], 64),
    "base": (768, 12, 12, [3, 6, 9, 12], [96, 192, 384, 768], 128),
    "large": (1024, 24, 16, [5, 12, 18, 24], [256, 512, 1024, 1024], 256),
}
ZOE_BINS = {"nyu": {"name": "nyu", "n_bins": 64, "min_depth": 1e-3, "max_depth": 10.0},
             "kitti": {"name": "kitti", "n_bins": 64, "min_depth": 1e-3, "max_depth": 80.0}}


def reference_hf_config(name: str) -> dict[str, Any]:
    """The published architecture of variant ``name`` as a transformers config dict (random weights).

    Reconstructed from the papers' reference code and the transformers conversion scripts; the parameter counts
    match the published ones (see the module docstring). A loaded checkpoint always uses its own config.json.
    """
    v = variant(name)
    if v.family == "depth_anything":
        hidden, layers, heads, out_idx, neck, fusion = DINOV2[v.arch]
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
        bins = [ZOE_BINS["nyu"], ZOE_BINS["kitti"]] if v.arch == "nyu_kitti" else [ZOE_BINS[v.arch]]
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


def variant(name: str) -> ExpertVariant:
    """The :class:`ExpertVariant` row of ``name``; an unknown name is a ``KeyError`` listing the experts."""
    if name not in VARIANTS:
        raise KeyError(f"unknown expert {name!r}; experts: {sorted(VARIANTS)}")
    return VARIANTS[name]
