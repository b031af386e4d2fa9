"""FastDepth (Wofk et al., ICRA 2019): MobileNet v1 encoder + NNConv5 decoder with additive skips.

Encoder — MobileNet v1 (width 1), ReLU6, PyTorch symmetric padding, BatchNorm eps 1e-5:
  layer 0: conv 3×3 s2 → 32; layers 1–13: depthwise-separable blocks
  64, 128↓, 128, 256↓, 256, 512↓, 512×5, 1024↓, 1024  → 1024 channels at 1/32.
Decoder — NNConv5: five blocks ``depthwise 5×5 → BN → ReLU → pointwise → BN → ReLU → nearest ×2`` with
channels 1024 → 512 → 256 → 128 → 64 → 32; after upsampling, decoder blocks 2, 3, 4 add the outputs of
encoder layers 5 (256 ch, 1/8), 3 (128 ch, 1/4) and 1 (64 ch, 1/2). Head: conv 1×1 → 1 with bias.
Output at full input resolution.

Parameters: 3,960,929 = encoder 3,206,976 + decoder 753,953 (γ/β of every BatchNorm counted, running
statistics not); the paper's 3,960,930 less its head BatchNorm's γ/β (2) plus the head conv's bias (1);
0.737 GMACs at 224×224 (the tests check both).

Deviation (documented on purpose): the original head is ``conv 1×1 (no bias) → BN → ReLU`` and regresses
depth directly. Here the head's output is the logit z of ``DepthModel`` (its ``depth_map``), and

* the final ReLU is dropped: it would force z ≥ 0, i.e. depth ≥ the middle of the range;
* the final BatchNorm is dropped and the conv gets a bias: a BatchNorm on the single output channel normalises
  the prediction itself — in training every batch's mean logit is forced to β whatever the scene, in eval the
  running statistics of earlier batches are used instead — so the network cannot express a batch whose depth is
  mostly near or mostly far, and the train/eval outputs disagree (measured in docs/MODELS.md). Without the BN
  the He fan-out initialisation (n = 1 for a 1×1 conv to one channel: std √2) would make the initial logits
  large, so the head conv keeps PyTorch's default fan-in initialisation (U(±1/√32)) and its bias starts at the
  logit of the initial depth (``DepthModel.init_output``).
Weights start from FastDepth's He-normal initialisation (no ImageNet weights can be downloaded here).
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .base import DepthModel, check_int_tuple
from .blocks import ConvBNAct, DepthwiseSeparable, init_he_fan_out_
from .profile import count_parameters
from .registry import register_model

#: MobileNet v1 layers 1–13 as (out_channels, stride)
MOBILENET_V1_PLAN = ((64, 1), (128, 2), (128, 1), (256, 2), (256, 1), (512, 2),
                     (512, 1), (512, 1), (512, 1), (512, 1), (512, 1), (1024, 2), (1024, 1))
DECODER_CHANNELS = (1024, 512, 256, 128, 64, 32)
#: decoder block (1-based) → encoder layer whose output it adds after upsampling
SKIPS = {2: 5, 3: 3, 4: 1}


class MobileNetV1Encoder(nn.Module):
    """MobileNet v1 features: ``layers[0]`` the stem, ``layers[i]`` block i; returns ``(x, {i: output})`` for the
    skip layers 1, 3, 5."""

    def __init__(self, act: str = "relu6", bn_eps: float = 1e-5) -> None:
        super().__init__()
        opts = dict(padding="symmetric", act=act, bn_eps=bn_eps)
        layers: list[nn.Module] = [ConvBNAct(3, 32, 3, 2, **opts)]
        cin = 32
        for cout, stride in MOBILENET_V1_PLAN:
            layers.append(DepthwiseSeparable(cin, cout, stride, 3, **opts))
            cin = cout
        self.layers = nn.ModuleList(layers)
        self.out_channels = cin

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, dict[int, torch.Tensor]]:
        skips: dict[int, torch.Tensor] = {}
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i in SKIPS.values():
                skips[i] = x
        return x, skips


class NNConv5Decoder(nn.Module):
    """Five ``[dw 5×5 + BN + ReLU → pw + BN + ReLU → nearest ×2]`` blocks with additive skips; ``forward``
    returns the head's input (32 ch, full resolution), ``head`` is ``conv 1×1`` with bias (the logit; no BN)."""

    def __init__(self, channels: Sequence[int] = DECODER_CHANNELS, bn_eps: float = 1e-5) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            DepthwiseSeparable(cin, cout, 1, 5, padding="symmetric", act="relu", bn_eps=bn_eps)
            for cin, cout in zip(channels[:-1], channels[1:]))
        self.out_channels = channels[-1]
        self.head = nn.Sequential(nn.Conv2d(self.out_channels, 1, 1, bias=True))

    def forward(self, x: torch.Tensor, skips: dict[int, torch.Tensor]) -> torch.Tensor:
        for i, block in enumerate(self.blocks, start=1):
            x = F.interpolate(block(x), scale_factor=2.0, mode="nearest")
            if i in SKIPS:
                x = x + skips[SKIPS[i]]
        return x


class FastDepth(DepthModel):
    """FastDepth: ``[B,3,H,W]`` RGB → depth ``[B,1,H,W]`` (H, W divisible by 32)."""

    input_multiple = 32  # five stride-2 stages with skip connections

    def __init__(self, *, input_size: Sequence[int] = (224, 224), min_depth: float = 0.1,
                 max_depth: float = 10.0, refine: Sequence[str] = ()) -> None:
        input_size = check_int_tuple("fastdepth", "input_size (H, W)", input_size, 2)
        super().__init__(input_size=input_size, output_stride=1, min_depth=min_depth, max_depth=max_depth,
                         refine=refine)
        self.encoder = MobileNetV1Encoder()
        self.decoder = NNConv5Decoder()
        init_he_fan_out_(self.encoder)
        init_he_fan_out_(self.decoder)
        self.decoder.head[0].reset_parameters()  # fan-in init for the logit (module docstring)
        self.init_pre_head(self.decoder.out_channels)

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        features, skips = self.encoder(x)
        return self.decoder.head(self.pre_head(self.decoder(features, skips)))

    def parameter_breakdown(self) -> dict[str, int]:
        """Trainable parameters of ``encoder``, ``decoder`` (head included), ``pre_head`` and ``total``."""
        return {"encoder": count_parameters(self.encoder), "decoder": count_parameters(self.decoder),
                "pre_head": count_parameters(self.pre_head), "total": count_parameters(self)}


@register_model
def fastdepth(input_size: Sequence[int] = (224, 224), min_depth: float = 0.1, max_depth: float = 10.0,
              refine: Sequence[str] = ()) -> FastDepth:
    """FastDepth (3.96 M parameters, 0.74 GMACs; head without its BatchNorm): 224×224 → 224×224, NYU range 0.1–10 m."""
    return FastDepth(input_size=input_size, min_depth=min_depth, max_depth=max_depth, refine=refine)
