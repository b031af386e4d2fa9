"""MobileNet v1 building blocks shared by SPEED and FastDepth.

Two padding conventions exist for the same MobileNet v1 layers, and they give different numbers:

- ``"same-tf"`` — TensorFlow/Keras "same": for a k×k kernel with stride s on an input divisible by s, the
  total padding is ``max(k − s, 0)``, split as ``before = total // 2``, ``after = total − before``. For the
  3×3 stride-2 layers that is (0, 1): **bottom/right by one only**, applied with an explicit
  ``ZeroPad2d((0, 1, 0, 1))`` followed by an unpadded convolution (Keras' MobileNet does exactly this).
  For stride 1 it is the symmetric (k−1)/2. (TensorFlow pads odd-sized stride-2 inputs symmetrically; the
  models here require sides divisible by 32, so every stride-2 input is even and (0, 1) is exact.)
- ``"symmetric"`` — PyTorch's ``padding = (k − 1) / 2`` on every side, whatever the stride (FastDepth).

Also here: Keras' ``SeparableConv2D``, the activations by name, HPO2 ("channel trimming") and the two
weight initialisations (Keras' Glorot-uniform defaults, and FastDepth's He-normal).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import torch
from torch import nn

PADDING_MODES = ("same-tf", "symmetric")
ACTIVATIONS = ("relu6", "relu", "none")


def make_activation(name: str) -> nn.Module:
    """``"relu6"`` → ``ReLU6``, ``"relu"`` → ``ReLU``, ``"none"`` → ``Identity``."""
    if name == "relu6":
        return nn.ReLU6()
    if name == "relu":
        return nn.ReLU()
    if name == "none":
        return nn.Identity()
    raise ValueError(f"unknown activation {name!r}; choose from {list(ACTIVATIONS)}")


def same_padding(kernel_size: int, stride: int, mode: str) -> tuple[int, int]:
    """Padding ``(before, after)`` along one axis for an odd ``kernel_size`` and ``stride`` under ``mode``.

    same-tf: total = max(k − s, 0), before = total // 2, after = total − before (input divisible by s).
    symmetric: before = after = (k − 1) / 2.
    """
    if kernel_size < 1 or kernel_size % 2 == 0:
        raise ValueError(f"kernel_size must be a positive odd integer, got {kernel_size}")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if mode == "symmetric":
        return (kernel_size - 1) // 2, (kernel_size - 1) // 2
    if mode == "same-tf":
        total = max(kernel_size - stride, 0)
        return total // 2, total - total // 2
    raise ValueError(f"unknown padding mode {mode!r}; choose from {list(PADDING_MODES)}")


def _pad_and_conv_padding(kernel_size: int, stride: int, mode: str) -> tuple[nn.Module, int]:
    """An explicit pad module (``ZeroPad2d`` when asymmetric, else ``Identity``) and the conv's own padding."""
    before, after = same_padding(kernel_size, stride, mode)
    if before == after:
        return nn.Identity(), before
    return nn.ZeroPad2d((before, after, before, after)), 0


def make_bn(channels: int, eps: float = 1e-5, momentum: float = 0.1) -> nn.BatchNorm2d:
    """``BatchNorm2d`` with trainable γ/β (PyTorch momentum convention: new = (1−m)·old + m·batch)."""
    return nn.BatchNorm2d(channels, eps=eps, momentum=momentum)


def make_norm(channels: int, bn: bool, eps: float = 1e-5, momentum: float = 0.1) -> nn.Module:
    """:func:`make_bn` when ``bn``, else ``Identity`` (BatchNorm folded into the preceding conv's bias)."""
    return make_bn(channels, eps, momentum) if bn else nn.Identity()


class ConvBNAct(nn.Sequential):
    """``[pad] → Conv2d k×k (stride s) → BatchNorm → act``: MobileNet v1's first layer.

    ``bn=False``: the BatchNorm is folded into the conv (``y = γ(Wx − μ)/σ + β = W'x + b'`` with
    ``W' = γW/σ``, ``b' = β − γμ/σ``), so the conv carries a bias and ``bn`` is ``Identity`` (imported
    inference graphs such as TFLite files, which store only W' and b')."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, stride: int = 1,
                 padding: str = "same-tf", act: str = "relu6", bn_eps: float = 1e-5,
                 bn_momentum: float = 0.1, bn: bool = True) -> None:
        pad, conv_pad = _pad_and_conv_padding(kernel_size, stride, padding)
        super().__init__(OrderedDict([
            ("pad", pad),
            ("conv", nn.Conv2d(in_channels, out_channels, kernel_size, stride, conv_pad, bias=not bn)),
            ("bn", make_norm(out_channels, bn, bn_eps, bn_momentum)),
            ("act", make_activation(act)),
        ]))


class DepthwiseSeparable(nn.Module):
    """MobileNet v1 block: ``[pad] → depthwise k×k (stride s) → BN → act → pointwise 1×1 → BN → act``.

    Both convolutions are bias-free (the BatchNorms carry the shifts); with ``bn=False`` the BatchNorms are
    folded into the convs, which then carry biases (:class:`ConvBNAct`). ``forward_with_depthwise`` also
    returns the raw depthwise output (before its BatchNorm), which SPEED uses as a skip connection.
    """

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1, kernel_size: int = 3,
                 padding: str = "same-tf", act: str = "relu6", bn_eps: float = 1e-5,
                 bn_momentum: float = 0.1, bn: bool = True) -> None:
        super().__init__()
        self.pad, conv_pad = _pad_and_conv_padding(kernel_size, stride, padding)
        self.dw = nn.Conv2d(in_channels, in_channels, kernel_size, stride, conv_pad, groups=in_channels,
                            bias=not bn)
        self.dw_bn = make_norm(in_channels, bn, bn_eps, bn_momentum)
        self.dw_act = make_activation(act)
        self.pw = nn.Conv2d(in_channels, out_channels, 1, bias=not bn)
        self.pw_bn = make_norm(out_channels, bn, bn_eps, bn_momentum)
        self.pw_act = make_activation(act)
        self.in_channels, self.out_channels, self.stride = in_channels, out_channels, stride

    def forward_with_depthwise(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(block output, raw depthwise output before BatchNorm)``."""
        d = self.dw(self.pad(x))
        y = self.dw_act(self.dw_bn(d))
        y = self.pw_act(self.pw_bn(self.pw(y)))
        return y, d

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with_depthwise(x)[0]


class SeparableConv2d(nn.Module):
    """Keras ``SeparableConv2D`` (depth multiplier 1, stride 1, "same"): depthwise k×k → pointwise 1×1.

    One bias, after the pointwise, when ``bias``. Equivalent to a dense k×k convolution with the rank-one
    kernel ``W[o, i, :, :] = pw[o, i] · dw[i, :, :]`` at ``k²·C_in + C_in·C_out (+ C_out)`` parameters.
    """

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int = 3, bias: bool = True) -> None:
        super().__init__()
        _, pad = _pad_and_conv_padding(kernel_size, 1, "same-tf")
        self.dw = nn.Conv2d(in_channels, in_channels, kernel_size, 1, pad, groups=in_channels, bias=False)
        self.pw = nn.Conv2d(in_channels, out_channels, 1, bias=bias)
        self.in_channels, self.out_channels = in_channels, out_channels

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pw(self.dw(x))


def same_conv3x3(in_channels: int, out_channels: int, bias: bool, separable: bool) -> nn.Module:
    """A stride-1 "same" 3×3 convolution: Keras-style separable, or an ordinary dense ``Conv2d`` (SPEED's
    pyramid branches; not torchvision's bias-free strided ``conv3x3`` of :mod:`rtdepth.models.resnet`)."""
    if separable:
        return SeparableConv2d(in_channels, out_channels, 3, bias=bias)
    return nn.Conv2d(in_channels, out_channels, 3, 1, 1, bias=bias)


def hpo2(x: int) -> int:
    """HPO2: the highest power of two ≤ ``x`` (SPEED's channel trimming), e.g. 96 → 64, 48 → 32."""
    if x < 1:
        raise ValueError(f"hpo2 needs a positive integer, got {x}")
    return 1 << (int(x).bit_length() - 1)


def _conv_layers(module: nn.Module):
    return (m for m in module.modules() if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)))


def _init_bn_(module: nn.Module) -> None:
    """BatchNorm γ = 1, β = 0 (both frameworks' defaults)."""
    for m in module.modules():
        if isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


@torch.no_grad()
def init_keras_(module: nn.Module) -> nn.Module:
    """Keras defaults: Glorot-uniform kernels ``U(±√(6/(fan_in+fan_out)))``, zero biases, BN γ=1, β=0.

    PyTorch's ``xavier_uniform_`` computes the same ``fan_in + fan_out`` as Keras for dense, depthwise and
    transposed kernels (the two frameworks swap in/out axes, the sum is unchanged)."""
    for m in _conv_layers(module):
        nn.init.xavier_uniform_(m.weight)
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    _init_bn_(module)
    return module


@torch.no_grad()
def init_he_fan_out_(module: nn.Module) -> nn.Module:
    """FastDepth's initialisation: conv kernels ``N(0, √(2/n))`` with ``n = k_h·k_w·C_out`` (``C_in`` for
    transposed convs), zero biases, BN γ=1, β=0."""
    for m in _conv_layers(module):
        k = m.kernel_size[0] * m.kernel_size[1]
        n = k * (m.in_channels if isinstance(m, nn.ConvTranspose2d) else m.out_channels)
        m.weight.normal_(0.0, math.sqrt(2.0 / n))
        if m.bias is not None:
            nn.init.zeros_(m.bias)
    _init_bn_(module)
    return module


def count_bn_statistics(module: nn.Module) -> int:
    """Number of BatchNorm running-statistic entries (``running_mean`` + ``running_var``): what Keras lists as
    "non-trainable params"."""
    return sum(m.running_mean.numel() + m.running_var.numel() for m in module.modules()
               if isinstance(m, nn.modules.batchnorm._BatchNorm) and m.running_mean is not None)
