"""SPEED: Separable Pyramidal pooling EncodEr-Decoder (Papa et al., IEEE Access 2023).

A faithful port of the reference Keras model (input 192×256 RGB → depth 48×64), layer by layer:

Encoder — MobileNet v1 (width α = 1), BatchNorm eps 1e-3, ReLU6, TensorFlow "same" padding (stride-2
layers pad bottom/right by one, then convolve unpadded):
  stem conv 3×3 s2 → 32 · blocks 1–7 (64, 128↓, 128, 256↓, 256, 512↓, 512) · **DSPP** in place of blocks
  8–11 (512 → 512 + 4·128 = 1024) · block 12 (dw s2, pw → 1024) · block 13 (dw, pw → **256**, "lite").
  Skips S2, S4, S6 = the raw outputs of blocks 2, 4, 6's depthwise convs (before their BatchNorm).

DSPP(x), x of size h×w×C, bins b ∈ {2, 4, 6, 8}:
  p_b = AvgPool(kernel = stride = (max(h//b, 1), max(w//b, 1)))(x)
  y_b = Resize_bilinear(SepConv3×3(p_b) → C/4 (with bias, linear), (h, w))
  DSPP(x) = concat[x, y_2, y_4, y_6, y_8]

Decoder (plain ReLU), f = 256 channels after a 1×1 conv (with bias):
  up1: T = SameConvT(128); concat S6; ReLU; SepConv → HPO2(C/4) (no bias); ReLU
  up2, up3 (f = 64, 32): MDSPP(x) = concat[even, odd, x] with
        even = ReLU(SepConv(ReLU(concat[y_2, y_6])) → f/2), odd = the same on concat[y_4, y_8]
        (branches y_b as in DSPP but to f/4 and without bias; no biases anywhere in MDSPP);
        then SameConvT(f); concat skip; ReLU; SepConv → HPO2(C/4); ReLU
  head: conv 3×3 → 1 (with bias, linear) — its output is the logit z of ``DepthModel``.
SameConvT = TensorFlow's ``Conv2DTranspose(3, stride 2, "same")``: the full transposed convolution
((2H+1)×(2W+1)) cropped to its first 2H×2W rows/columns.

Parameter counts (checked by the tests): 2,658,129 trainable = encoder 2,154,816 (of which DSPP 281,088)
+ decoder 503,313; with the 13,184 BatchNorm running statistics the encoder is 2,168,000 and the model
2,671,313 — the figures of the reference's Keras summary (its "encoder" includes the DSPP and the BN
statistics, which is why encoder + DSPP + decoder ≠ total). Two details the prose summary leaves out but
the parameter count pins down: block 13 keeps its depthwise 3×3 (276,480 parameters with BN statistics, as
in the paper's Table 1), and the MDSPP branch convs carry no bias (503,313 exactly).

Deviations: BatchNorm uses PyTorch's momentum 0.1 (Keras' decay 0.99 would be ``bn_momentum=0.01``; it
only changes how fast running statistics follow training batches). DSPP/MDSPP pool kernels are computed
from the current feature size and clamped to ≥ 1 (Keras would fail with a zero pool size, e.g. at the 6×8
feature of a 96×128 input, b = 8: (6//8, 8//8) = (0, 1) → (1, 1), i.e. no pooling along that axis).

Variants: ``speed`` (192×256), ``speed_spp`` (the paper's SPP ablation, SPEED_Plite: ordinary dense 3×3
convs inside DSPP and MDSPP), ``speed_96x128`` (native 96×128 input → 24×32) and ``speed_050`` (the
reference encoder's MobileNet width multiplier α = 0.5; DSPP branches stay C/4 and the decoder width
follows the encoder output, as the paper defines them).
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .base import DepthModel, check_int_tuple
from .blocks import (ConvBNAct, DepthwiseSeparable, SeparableConv2d, same_conv3x3,
                     count_bn_statistics, hpo2, init_keras_)
from .profile import count_parameters
from .registry import Variant, register_variants

PYRAMID_BINS = (2, 4, 6, 8)
PYRAMID_CONVS = ("separable", "standard")
BN_EPS = 1e-3  # Keras BatchNormalization default


def pool_kernel(h: int, w: int, bins: int) -> tuple[int, int]:
    """Average-pool kernel (= stride) of one pyramid branch: ``(max(h // b, 1), max(w // b, 1))``."""
    return max(h // bins, 1), max(w // bins, 1)


def pyramid_pool(x: torch.Tensor, bins: int) -> torch.Tensor:
    """Average-pool ``x [B,C,h,w]`` with kernel = stride = :func:`pool_kernel` (valid, floor)."""
    k = pool_kernel(int(x.shape[-2]), int(x.shape[-1]), bins)
    return F.avg_pool2d(x, kernel_size=k, stride=k)


def _pyramid_branches(x: torch.Tensor, convs: nn.ModuleList, bins: Sequence[int]) -> list[torch.Tensor]:
    """``[resize(conv_b(pool_b(x)), (h, w)) for b in bins]`` (bilinear, align_corners=False)."""
    size = (int(x.shape[-2]), int(x.shape[-1]))
    return [F.interpolate(conv(pyramid_pool(x, b)), size=size, mode="bilinear", align_corners=False)
            for b, conv in zip(bins, convs)]


class SameConvTranspose2d(nn.Module):
    """TensorFlow ``Conv2DTranspose(padding="same")``: output exactly ``stride·H × stride·W``.

    The full transposed convolution has ``(H−1)·s + k`` rows; TF crops ``max(k − s, 0) // 2`` at the start
    and the rest at the end (the adjoint of the TF-"same" strided conv). For k = 3, s = 2: the first 2H×2W.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, stride: int = 2,
                 bias: bool = False) -> None:
        super().__init__()
        if kernel_size < stride:
            raise ValueError(f"SameConvTranspose2d needs kernel_size >= stride, got {kernel_size} < {stride}")
        self.conv = nn.ConvTranspose2d(in_channels, out_channels, kernel_size, stride, padding=0, bias=bias)
        self.stride = stride
        self.crop = (kernel_size - stride) // 2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = int(x.shape[-2]) * self.stride, int(x.shape[-1]) * self.stride
        c = self.crop
        return self.conv(x)[..., c:c + h, c:c + w]


class DSPP(nn.Module):
    """Depthwise separable pyramid pooling: ``concat[x, y_2, y_4, y_6, y_8]`` (see module docstring)."""

    def __init__(self, channels: int, branch_channels: int | None = None, bins: Sequence[int] = PYRAMID_BINS,
                 separable: bool = True) -> None:
        super().__init__()
        self.bins = tuple(int(b) for b in bins)
        self.branch_channels = channels // 4 if branch_channels is None else branch_channels
        self.branches = nn.ModuleList(same_conv3x3(channels, self.branch_channels, bias=True, separable=separable)
                                      for _ in self.bins)
        self.out_channels = channels + len(self.bins) * self.branch_channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x, *_pyramid_branches(x, self.branches, self.bins)], dim=1)


class MDSPP(nn.Module):
    """Mixed DSPP: branches to f/4 (no bias); even = (b2, b6), odd = (b4, b8), each ReLU → 3×3 conv to f/2
    → ReLU; output ``concat[even, odd, x]`` with ``f + C_in`` channels (for even f)."""

    def __init__(self, channels: int, filters: int, bins: Sequence[int] = PYRAMID_BINS,
                 separable: bool = True) -> None:
        super().__init__()
        if len(bins) != 4:
            raise ValueError(f"MDSPP mixes exactly four branches (even, odd pairs), got bins {tuple(bins)}")
        self.bins = tuple(int(b) for b in bins)
        q, h = filters // 4, filters // 2
        self.branches = nn.ModuleList(same_conv3x3(channels, q, bias=False, separable=separable) for _ in self.bins)
        self.even = same_conv3x3(2 * q, h, bias=False, separable=separable)
        self.odd = same_conv3x3(2 * q, h, bias=False, separable=separable)
        self.out_channels = 2 * h + channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y2, y4, y6, y8 = _pyramid_branches(x, self.branches, self.bins)
        even = F.relu(self.even(F.relu(torch.cat([y2, y6], dim=1))))
        odd = F.relu(self.odd(F.relu(torch.cat([y4, y8], dim=1))))
        return torch.cat([even, odd, x], dim=1)


class UpBlock(nn.Module):
    """UpS block: ``[MDSPP] → SameConvT(f) → concat skip → ReLU → SepConv → HPO2(C/4) → ReLU`` (no biases)."""

    def __init__(self, in_channels: int, skip_channels: int, filters: int, mdspp: bool,
                 separable: bool = True) -> None:
        super().__init__()
        self.mdspp = MDSPP(in_channels, filters, separable=separable) if mdspp else None
        up_in = self.mdspp.out_channels if self.mdspp is not None else in_channels
        self.up = SameConvTranspose2d(up_in, filters, 3, 2, bias=False)
        cat = filters + skip_channels
        self.out_channels = hpo2(cat // 4)
        self.conv = SeparableConv2d(cat, self.out_channels, 3, bias=False)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        if self.mdspp is not None:
            x = self.mdspp(x)
        x = F.relu(torch.cat([self.up(x), skip], dim=1))
        return F.relu(self.conv(x))


class SpeedEncoder(nn.Module):
    """MobileNet v1 (blocks 1–7) → DSPP → blocks 12, 13; returns ``(features, [S2, S4, S6])``."""

    def __init__(self, width: float = 1.0, separable: bool = True, bn_momentum: float = 0.1) -> None:
        super().__init__()

        def c(n: int) -> int:  # Keras MobileNet: int(filters · α)
            return max(int(n * width), 1)

        bn = dict(padding="same-tf", act="relu6", bn_eps=BN_EPS, bn_momentum=bn_momentum)
        self.stem = ConvBNAct(3, c(32), 3, 2, **bn)
        plan = [(64, 1), (128, 2), (128, 1), (256, 2), (256, 1), (512, 2), (512, 1)]  # blocks 1–7
        blocks, cin = [], c(32)
        for cout, stride in plan:
            blocks.append(DepthwiseSeparable(cin, c(cout), stride, 3, **bn))
            cin = c(cout)
        self.blocks = nn.ModuleList(blocks)  # blocks[i] is MobileNet block i + 1
        self.dspp = DSPP(cin, separable=separable)
        self.block12 = DepthwiseSeparable(self.dspp.out_channels, c(1024), 2, 3, **bn)
        self.block13 = DepthwiseSeparable(c(1024), c(256), 1, 3, **bn)
        self.out_channels = c(256)
        #: channels of S2, S4, S6 (the inputs of blocks 2, 4, 6)
        self.skip_channels = (self.blocks[1].in_channels, self.blocks[3].in_channels, self.blocks[5].in_channels)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
        x = self.stem(x)
        skips = []
        for i, block in enumerate(self.blocks, start=1):
            x, dw = block.forward_with_depthwise(x)
            if i in (2, 4, 6):
                skips.append(dw)
        x = self.dspp(x)
        x = self.block13(self.block12(x))
        return x, skips


class SpeedDecoder(nn.Module):
    """1×1 conv → up1 → up2 (MDSPP) → up3 (MDSPP); ``forward`` returns the head's input, ``head`` the 3×3 conv
    to one logit channel (applied by the model, so that refinement plug-ins can sit before it)."""

    def __init__(self, in_channels: int, skip_channels: Sequence[int], filters: int | None = None,
                 separable: bool = True) -> None:
        super().__init__()
        s2, s4, s6 = skip_channels
        f = in_channels if filters is None else filters
        self.conv0 = nn.Conv2d(in_channels, f, 1, bias=True)
        self.up1 = UpBlock(f, s6, f // 2, mdspp=False, separable=separable)
        self.up2 = UpBlock(self.up1.out_channels, s4, f // 4, mdspp=True, separable=separable)
        self.up3 = UpBlock(self.up2.out_channels, s2, f // 8, mdspp=True, separable=separable)
        self.out_channels = self.up3.out_channels
        self.head = nn.Conv2d(self.out_channels, 1, 3, 1, 1, bias=True)

    def forward(self, x: torch.Tensor, skips: Sequence[torch.Tensor]) -> torch.Tensor:
        s2, s4, s6 = skips
        x = self.conv0(x)
        return self.up3(self.up2(self.up1(x, s6), s4), s2)


class SPEED(DepthModel):
    """SPEED depth network (see module docstring): ``[B,3,H,W]`` RGB → depth ``[B,1,H/4,W/4]``."""

    input_multiple = 32  # five stride-2 stages with skip connections

    def __init__(self, *, input_size: Sequence[int] = (192, 256), min_depth: float = 0.1,
                 max_depth: float = 10.0, refine: Sequence[str] = (), width: float = 1.0,
                 pyramid_conv: str = "separable", bn_momentum: float = 0.1) -> None:
        input_size = check_int_tuple("speed", "input_size (H, W)", input_size, 2)
        if not 0.0 < width <= 4.0:
            raise ValueError(f"speed: width must lie in (0, 4], got {width}")
        if pyramid_conv not in PYRAMID_CONVS:
            raise ValueError(f"speed: pyramid_conv must be one of {list(PYRAMID_CONVS)}, got {pyramid_conv!r}")
        if not 0.0 < bn_momentum <= 1.0:
            raise ValueError(f"speed: bn_momentum must lie in (0, 1], got {bn_momentum}")
        super().__init__(input_size=input_size, output_stride=4, min_depth=min_depth, max_depth=max_depth,
                         refine=refine)
        separable = pyramid_conv == "separable"
        self.encoder = SpeedEncoder(width, separable, bn_momentum)
        self.decoder = SpeedDecoder(self.encoder.out_channels, self.encoder.skip_channels, separable=separable)
        init_keras_(self.encoder)
        init_keras_(self.decoder)
        self.init_pre_head(self.decoder.out_channels)

    @property
    def dspp(self) -> DSPP:
        """The encoder's DSPP layer (a part of ``encoder``, exposed for inspection)."""
        return self.encoder.dspp

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        features, skips = self.encoder(x)
        return self.decoder.head(self.pre_head(self.decoder(features, skips)))

    def parameter_breakdown(self, include_bn_statistics: bool = False) -> dict[str, int]:
        """Parameters of ``encoder`` (DSPP included), ``dspp``, ``decoder`` (head included), ``pre_head`` and
        ``total``; with ``include_bn_statistics`` BatchNorm running mean/var are added (Keras' totals)."""
        def n(m: nn.Module) -> int:
            return count_parameters(m) + (count_bn_statistics(m) if include_bn_statistics else 0)

        return {"encoder": n(self.encoder), "dspp": n(self.encoder.dspp), "decoder": n(self.decoder),
                "pre_head": n(self.pre_head), "total": n(self)}


# --- registered variants (data, not code): the defaults that differ from ``SPEED``'s ----------------------
VARIANTS = {
    "speed": Variant("SPEED (2.66 M trainable parameters, 0.42 GMACs): 192×256 → 48×64, NYU range 0.1–10 m."),
    "speed_spp": Variant("SPEED_Plite, the paper's SPP ablation: ordinary 3×3 convs inside DSPP and MDSPP "
                         "(4.79 M parameters).", fixed={"pyramid_conv": "standard"}),
    "speed_96x128": Variant("SPEED at native 96×128 input → 24×32 depth (same weights shape as ``speed``, ¼ of "
                            "the compute).", defaults={"input_size": (96, 128)}),
    "speed_050": Variant("SPEED with MobileNet width multiplier α = 0.5 (the reference encoder's ``alpha``): "
                         "192×256 → 48×64.", defaults={"width": 0.5}),
}
register_variants(SPEED, VARIANTS)
