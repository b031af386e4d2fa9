"""A trivial reference predictor: constant depth.

``ConstantDepth(value)`` predicts the same depth ``value`` (metres) at every pixel. With ``value`` set to
the median ground-truth depth of a *training* set it is the "mean-depth predictor" that every learned model
must beat; its abs_rel on a test set says how much of the metric is explained by the scene's depth scale alone.
"""

from __future__ import annotations

import torch
from torch import nn


class ConstantDepth(nn.Module):
    """Predicts ``value`` metres everywhere; declares ``input_size`` and ``output_kind`` like a DepthModel."""

    output_kind = "metric"
    output_stride = 1

    def __init__(self, value: float, input_size: tuple[int, int] = (192, 256)) -> None:
        super().__init__()
        if not value > 0:
            raise ValueError(f"ConstantDepth: value must be positive metres, got {value}")
        self.value = float(value)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.model_name = f"constant({self.value:g} m)"

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"ConstantDepth: image must be [B,3,H,W], got {tuple(image.shape)}")
        return torch.full((image.shape[0], 1, *image.shape[-2:]), self.value, dtype=torch.float32)
