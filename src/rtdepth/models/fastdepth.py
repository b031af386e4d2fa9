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

Variants (``VARIANTS``): ``fastdepth`` (above) and ``fastdepth_nyu``, the authors' NetAdapt-pruned network at
the channel widths of the published NYU Depth v2 weights (:mod:`rtdepth.models.tflite_import` reads them from
the int8 TFLite file; ``rtdepth/assets/models/fastdepth_nyu`` ships them):
  encoder 16, 56, 88, 120↓, 144, 256↓, 408, 376, 272, 288, 296, 328, 480↓, 512 (strides as above),
  decoder 200, 256, 120, 56, 16 — 1,352,225 parameters, 0.366 GMACs (the unpruned network above: 3.96 M,
  0.737 GMACs); with its BatchNorms unfolded 1,360,785, the 1.36 M quoted for the authors' release.
It is the inference graph of the file: BatchNorm folded into the convs (``batchnorm=False``: convs with bias),
input RGB in [0, 1] without mean/std normalisation (``mean = 0, std = 1``, as dwofk's loader feeds it), and
the head ``conv 1×1 → ReLU`` regressing metres, i.e. the ``linear`` depth map ``clamp(z, d_min, d_max)`` with
d_max = 255 · 0.0716998 m = 18.28 m (the largest value of the file's uint8 output) and d_min = 1 mm in place of
the ReLU's 0 (depth must be positive).

It is a fixed-camera model: trained on NYU's Kinect (fx = 518.86 px at 640×480) through dwofk's preprocessing
``resize ×250/480 → centre-crop 228×304 → resize 224×224`` (:data:`NYU_PREPROCESS`), so at the network input
fx = 518.86 · (250/480) · (224/304) = 199.12 px and fy = 519.47 · (250/480) · (224/228) = 265.8 px (the last
resize is anisotropic). The crop keeps 91.2 % of both sides, so a 4:3 frame resized whole to 224×224 (what
``predict`` does) has the same aspect at the input and only its fx differs: :func:`nyu_input_focal` is the
canonical focal of ``assets/models/fastdepth_nyu_metric`` (the same weights with ``canonical_focal``).
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .base import IMAGENET_MEAN, IMAGENET_STD, DepthModel, check_int_tuple
from .blocks import ConvBNAct, DepthwiseSeparable, init_he_fan_out_
from .profile import count_parameters
from .registry import Variant, register_variants

#: MobileNet v1 layers 1–13 as (out_channels, stride)
MOBILENET_V1_PLAN = ((64, 1), (128, 2), (128, 1), (256, 2), (256, 1), (512, 2),
                     (512, 1), (512, 1), (512, 1), (512, 1), (512, 1), (1024, 2), (1024, 1))
#: output channels of encoder layers 0 (the stem) to 13
ENCODER_CHANNELS = (32,) + tuple(c for c, _ in MOBILENET_V1_PLAN)
#: output channels of the five decoder blocks (their input: the encoder's last layer)
DECODER_CHANNELS = (512, 256, 128, 64, 32)
#: the published NetAdapt-pruned NYU network (the TFLite file's widths, module docstring)
NYU_ENCODER_CHANNELS = (16, 56, 88, 120, 144, 256, 408, 376, 272, 288, 296, 328, 480, 512)
NYU_DECODER_CHANNELS = (200, 256, 120, 56, 16)
#: decoder block (1-based) → encoder layer whose output it adds after upsampling
SKIPS = {2: 5, 3: 3, 4: 1}
NO_NORMALISATION = dict(mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0))
#: NYU Depth v2's colour camera (the NYU toolbox's fx_rgb, pixels at 640×480)
NYU_FX = 518.8579
#: dwofk/fast-depth's NYU evaluation transform (dataloaders/nyu.py): (resize factor of the 480×640 frame,
#: centre crop (H, W), network input (H, W))
NYU_PREPROCESS = (250.0 / 480.0, (228, 304), (224, 224))


def nyu_input_focal(fx: float = NYU_FX) -> float:
    """fx at the network input of an image taken with ``fx`` at 640×480 after :data:`NYU_PREPROCESS`:
    ``fx · s · W_in / W_crop`` (the resize scales it, the crop keeps it) = 199.12 px for NYU's camera."""
    scale, (_, crop_w), (_, in_w) = NYU_PREPROCESS
    return float(fx) * scale * in_w / crop_w


class MobileNetV1Encoder(nn.Module):
    """MobileNet v1 features: ``layers[0]`` the stem, ``layers[i]`` block i, with output widths ``channels``
    (14 numbers) and the strides of :data:`MOBILENET_V1_PLAN`; returns ``(x, {i: output})`` for the skip layers
    1, 3, 5. ``batchnorm=False``: BatchNorm folded into the convs (:class:`ConvBNAct`)."""

    def __init__(self, act: str = "relu6", bn_eps: float = 1e-5, channels: Sequence[int] = ENCODER_CHANNELS,
                 batchnorm: bool = True) -> None:
        super().__init__()
        opts = dict(padding="symmetric", act=act, bn_eps=bn_eps, bn=batchnorm)
        layers: list[nn.Module] = [ConvBNAct(3, channels[0], 3, 2, **opts)]
        cin = channels[0]
        for cout, (_, stride) in zip(channels[1:], MOBILENET_V1_PLAN):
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
    """Five ``[dw 5×5 + BN + ReLU → pw + BN + ReLU → nearest ×2]`` blocks with additive skips, ``channels`` =
    the encoder's output width then the five blocks'; ``forward`` returns the head's input (full
    resolution), ``head`` is ``conv 1×1`` with bias (the logit; no BN)."""

    def __init__(self, channels: Sequence[int] = (1024, *DECODER_CHANNELS), bn_eps: float = 1e-5,
                 batchnorm: bool = True) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(
            DepthwiseSeparable(cin, cout, 1, 5, padding="symmetric", act="relu", bn_eps=bn_eps, bn=batchnorm)
            for cin, cout in zip(channels[:-1], channels[1:]))
        self.out_channels = channels[-1]
        self.head = nn.Sequential(nn.Conv2d(self.out_channels, 1, 1, bias=True))

    def forward(self, x: torch.Tensor, skips: dict[int, torch.Tensor]) -> torch.Tensor:
        for i, block in enumerate(self.blocks, start=1):
            x = F.interpolate(block(x), scale_factor=2.0, mode="nearest")
            if i in SKIPS:
                x = x + skips[SKIPS[i]]
        return x


def check_widths(encoder: Sequence[int], decoder: Sequence[int]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Validate ``encoder_channels`` (14 widths) and ``decoder_channels`` (5): an additive skip needs decoder
    block b's width to equal that of the encoder layer it adds (:data:`SKIPS`)."""
    enc = check_int_tuple("fastdepth", "encoder_channels", encoder, len(ENCODER_CHANNELS))
    dec = check_int_tuple("fastdepth", "decoder_channels", decoder, len(DECODER_CHANNELS))
    for block, layer in SKIPS.items():
        if dec[block - 1] != enc[layer]:
            raise ValueError(f"fastdepth: decoder block {block} ({dec[block - 1]} channels) adds encoder layer "
                             f"{layer} ({enc[layer]} channels); the widths must match")
    return enc, dec


class FastDepth(DepthModel):
    """FastDepth: ``[B,3,H,W]`` RGB → depth ``[B,1,H,W]`` (H, W divisible by 32)."""

    input_multiple = 32  # five stride-2 stages with skip connections

    def __init__(self, *, input_size: Sequence[int] = (224, 224), min_depth: float = 0.1,
                 max_depth: float = 10.0, refine: Sequence[str] = (),
                 encoder_channels: Sequence[int] = ENCODER_CHANNELS,
                 decoder_channels: Sequence[int] = DECODER_CHANNELS, batchnorm: bool = True,
                 mean: Sequence[float] = IMAGENET_MEAN, std: Sequence[float] = IMAGENET_STD) -> None:
        input_size = check_int_tuple("fastdepth", "input_size (H, W)", input_size, 2)
        enc, dec = check_widths(encoder_channels, decoder_channels)
        if not isinstance(batchnorm, bool):
            raise ValueError(f"fastdepth: batchnorm must be true or false, got {batchnorm!r}")
        super().__init__(input_size=input_size, output_stride=1, min_depth=min_depth, max_depth=max_depth,
                         refine=refine, mean=mean, std=std)
        self.encoder = MobileNetV1Encoder(channels=enc, batchnorm=batchnorm)
        self.decoder = NNConv5Decoder((enc[-1], *dec), batchnorm=batchnorm)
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


# --- registered variants (data, not code): the defaults that differ from ``FastDepth``'s ----------------
#: the largest depth of the NYU file's uint8 output: 255 · its scale 0.0716998 m
NYU_MAX_DEPTH = 18.283
VARIANTS = {
    "fastdepth": Variant("FastDepth (3.96 M parameters, 0.74 GMACs; head without its BatchNorm): 224×224 → "
                         "224×224, NYU range 0.1–10 m."),
    "fastdepth_nyu": Variant(
        "FastDepth as published for NYU Depth v2 (NetAdapt-pruned, 1.35 M parameters, BatchNorm folded, "
        "RGB/255 input, ReLU metres 0–18.3 m): 224×224 → 224×224; weights in assets/models/fastdepth_nyu.",
        defaults={"min_depth": 1e-3, "max_depth": NYU_MAX_DEPTH, "encoder_channels": NYU_ENCODER_CHANNELS,
                  "decoder_channels": NYU_DECODER_CHANNELS, "batchnorm": False, **NO_NORMALISATION},
        depth_map="linear"),
}
register_variants(FastDepth, VARIANTS)
