"""Test fixtures for the foundation experts: tiny random transformers configurations (same topology as the
published variants, widths of 8–32), so that every expert builds and runs in well under a second, offline.

Used as ``create_model(name, weights=None, hf_config=tiny_hf_config(name))``.
"""

from __future__ import annotations

from typing import Any

from rtdepth.models.experts import VARIANTS
from rtdepth.models.experts.variants import ZOE_BINS


def tiny_hf_config(name: str) -> dict[str, Any]:
    """A tiny random configuration of variant ``name``'s family (same topology, widths of 8–32; ~0.1–0.5 M
    parameters): for tests."""
    v = VARIANTS[name]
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
        bins = [ZOE_BINS["nyu"], ZOE_BINS["kitti"]] if v.arch == "nyu_kitti" else [ZOE_BINS[v.arch]]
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
