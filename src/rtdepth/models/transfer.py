"""Encoder transfer: start another network's encoder from a FastDepth's MobileNet v1 (``model.init_encoder``).

FastDepth's encoder (:class:`~rtdepth.models.fastdepth.MobileNetV1Encoder`) is MobileNet v1: ``layers[0]`` the
stem ``conv 3×3 s2``, ``layers[i]`` block i = ``depthwise 3×3 → pointwise 1×1``. A target takes it layer by
layer through a mapping (data, :data:`MOBILENET_MAPS`: FastDepth layer i → the target module that plays MobileNet
layer i), **one convolution at a time, in order, while the kernel shapes are equal**: the first convolution that
does not fit ends the transfer, because every channel after it comes from a layer that was not copied (a later
conv of equal shape — ``fastdepth_nyu``'s block 6 depthwise and SPEED's are both 256 × 3 × 3 — would filter
features that no longer correspond). Everything else keeps its initialisation and is listed as skipped with
both shapes and the reason (:class:`TransferReport`). The target's families:

* ``SPEED`` (every ``speed*`` variant): MobileNet v1 stem and blocks 1–7 (blocks 8–11 are its DSPP; its blocks
  12–13 take the DSPP's concatenation, so they never fit a MobileNet's layers 12–13 and are not mapped);
* ``FastDepth``: all 14 layers (a pruned and an unpruned FastDepth share no width but the stem's input).

EMTNet (a conv stem of C/2, Local and Mobile-Transformer blocks) and MonoDepth (ResNet: a 7×7 stem to 64) have no
MobileNet layer to map: :func:`transfer_encoder` says so with their first layer's shape.

What a copied convolution becomes (exact up to the differences named here):

* a *folded* source conv (``fastdepth_nyu``: BatchNorm folded into the conv, ``y = W'x + b'``) into a target
  conv followed by BatchNorm: the kernel is copied and the BatchNorm set to pass the bias on, ``γ = 1``,
  ``β = b'``, running mean 0, running variance ``1 − ε``, so ``BN(W'x) = W'x + b'``;
* the stem also absorbs the input normalisations: the source sees ``(x − m_s)/s_s``, the target
  ``(x − m_t)/s_t``, so ``W_t[:, c] = W_s[:, c] · s_t,c / s_s,c`` and
  ``b_t = b_s + Σ_{c,u,v} W_s[:, c, u, v] · (m_t,c − m_s,c) / s_s,c`` — exact away from the zero-padded border;
* padding: SPEED's stride-2 layers pad TensorFlow's way (bottom/right only), FastDepth's symmetrically, so a
  copied stride-2 layer samples its input one pixel further down/right than in the source (the same filter on
  a grid shifted by one input pixel); stride-1 layers pad alike.

Measured shapes (``python -m rtdepth.models.transfer`` prints them; docs/REAL.md "Encoder transfer"): from
``fastdepth_nyu`` (widths 16, 56, 88, 120, …) ``speed_050`` (16, 32, 64, 64, …) takes the stem and block 1's
depthwise conv (640 parameters, the BatchNorms included); ``speed`` (32, 64, …) takes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from torch import nn

from .base import DepthModel
from .profile import count_parameters

__all__ = ["MOBILENET_MAPS", "TransferReport", "mobilenet_source_layers", "transfer_encoder"]

#: target class name → {FastDepth encoder layer index → the target's module path for MobileNet layer i}
MOBILENET_MAPS: dict[str, dict[int, str]] = {
    "SPEED": {0: "encoder.stem", **{i: f"encoder.blocks.{i - 1}" for i in range(1, 8)}},
    "FastDepth": {i: f"encoder.layers.{i}" for i in range(14)},
}
#: the convolutions of one MobileNet layer: (conv attribute, the BatchNorm after it); the stem is a ConvBNAct
_STEM = (("conv", "bn"),)
_BLOCK = (("dw", "dw_bn"), ("pw", "pw_bn"))


@dataclass
class TransferReport:
    """What :func:`transfer_encoder` copied (``loaded``) and left at its initialisation (``skipped``)."""

    source: str
    target: str
    loaded: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)
    parameters_loaded: int = 0
    parameters_target: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"source": self.source, "target": self.target, "loaded": self.loaded, "skipped": self.skipped,
                "parameters_loaded": self.parameters_loaded, "parameters_target": self.parameters_target}

    def lines(self) -> list[str]:
        share = self.parameters_loaded / max(self.parameters_target, 1)
        out = [(f"encoder transfer {self.source} → {self.target}: {len(self.loaded)} conv(s) loaded, "
                f"{self.parameters_loaded:,} of {self.parameters_target:,} parameters ({100 * share:.2f} %)")]
        out += [f"  loaded  {r['source']} → {r['target']} {r['shape']}" for r in self.loaded]
        out += [f"  skipped {r['source']} {r['source_shape']} → {r['target']} {r['target_shape']} ({r['reason']})"
                for r in self.skipped]
        return out


def mobilenet_source_layers(source: nn.Module) -> nn.ModuleList:
    """The source's MobileNet layers (a FastDepth's ``encoder.layers``); ``ValueError`` for anything else."""
    layers = getattr(getattr(source, "encoder", None), "layers", None)
    if not isinstance(layers, nn.ModuleList) or len(layers) != 14:
        raise ValueError(f"model.init_encoder: the source ({getattr(source, 'model_name', type(source).__name__)}) "
                         f"has no FastDepth MobileNet encoder (encoder.layers with 14 layers)")
    return layers


def _first_conv(model: nn.Module) -> tuple[str, tuple[int, ...]]:
    for name, m in model.named_modules():
        if isinstance(m, nn.Conv2d):
            return name, tuple(m.weight.shape)
    return "-", ()


def _norm_stats(model: nn.Module) -> tuple[torch.Tensor, torch.Tensor]:
    mean = getattr(model, "mean", torch.zeros(1, 3, 1, 1)).flatten().float()
    std = getattr(model, "std", torch.ones(1, 3, 1, 1)).flatten().float()
    return mean, std


@torch.no_grad()
def _copy_conv(src_conv: nn.Conv2d, src_bn: nn.Module, dst_conv: nn.Conv2d, dst_bn: nn.Module,
               norm: tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor] | None) -> None:
    """Copy one conv (+ its BatchNorm, or the folded bias) into the target's conv + BatchNorm / bias."""
    w = src_conv.weight.detach().clone()
    if isinstance(src_bn, nn.BatchNorm2d):  # fold the source's BatchNorm: y = γ(Wx − μ)/σ + β
        scale = src_bn.weight / torch.sqrt(src_bn.running_var + src_bn.eps)
        bias = src_bn.bias - scale * src_bn.running_mean
        w = w * scale.view(-1, 1, 1, 1)
    else:
        bias = src_conv.bias.detach().clone() if src_conv.bias is not None else torch.zeros(w.shape[0])
    if norm is not None:  # the stem: the source's input normalisation → the target's (module docstring)
        m_s, s_s, m_t, s_t = norm
        bias = bias + (w * ((m_t - m_s) / s_s).view(1, -1, 1, 1)).sum(dim=(1, 2, 3))
        w = w * (s_t / s_s).view(1, -1, 1, 1)
    dst_conv.weight.copy_(w)
    if isinstance(dst_bn, nn.BatchNorm2d):
        dst_bn.weight.fill_(1.0)
        dst_bn.bias.copy_(bias)
        dst_bn.running_mean.zero_()
        dst_bn.running_var.fill_(1.0 - dst_bn.eps)
        if dst_conv.bias is not None:
            dst_conv.bias.zero_()
    elif dst_conv.bias is not None:
        dst_conv.bias.copy_(bias)
    else:
        raise ValueError("target conv has neither a BatchNorm nor a bias to take the source's bias")


def transfer_encoder(source: DepthModel, target: DepthModel) -> TransferReport:
    """Copy ``source``'s MobileNet encoder into ``target`` where the kernel shapes are equal (module docstring).

    Raises ``ValueError`` when the target has no MobileNet mapping (naming its first layer's shape against the
    source's) or when no convolution fits at all (naming each mapped pair's shapes)."""
    src_layers = mobilenet_source_layers(source)
    src_name = getattr(source, "model_name", type(source).__name__)
    dst_name = getattr(target, "model_name", type(target).__name__)
    mapping = MOBILENET_MAPS.get(type(target).__name__)
    if mapping is None:
        path, shape = _first_conv(target)
        raise ValueError(f"model.init_encoder: {dst_name} has no MobileNet v1 encoder to take {src_name}'s "
                         f"(its first layer {path} is {list(shape)}, {src_name}'s stem "
                         f"{list(src_layers[0].conv.weight.shape)}); nothing can be transferred")
    report = TransferReport(src_name, dst_name, parameters_target=count_parameters(target))
    m_s, s_s = _norm_stats(source)
    m_t, s_t = _norm_stats(target)
    modules = dict(target.named_modules())
    broken: str | None = None  # the first conv that did not fit: the channels after it no longer correspond
    for i, path in mapping.items():
        src_layer, dst_layer = src_layers[i], modules[path]
        for conv_name, bn_name in (_STEM if i == 0 else _BLOCK):
            s_conv, d_conv = getattr(src_layer, conv_name), getattr(dst_layer, conv_name)
            entry = {"source": f"encoder.layers.{i}.{conv_name}", "target": f"{path}.{conv_name}",
                     "source_shape": list(s_conv.weight.shape), "target_shape": list(d_conv.weight.shape)}
            same = (s_conv.weight.shape == d_conv.weight.shape and s_conv.stride == d_conv.stride
                    and s_conv.groups == d_conv.groups)
            if broken is not None or not same:
                reason = "shapes differ" if not same else f"its input comes after {broken}, which was not loaded"
                report.skipped.append({**entry, "reason": reason})
                broken = broken or entry["source"]
                continue
            del entry["source_shape"], entry["target_shape"]
            norm = (m_s, s_s, m_t, s_t) if i == 0 else None
            d_bn = getattr(dst_layer, bn_name)
            _copy_conv(s_conv, getattr(src_layer, bn_name), d_conv, d_bn, norm)
            report.loaded.append({**entry, "shape": list(d_conv.weight.shape)})
            report.parameters_loaded += d_conv.weight.numel() + (
                2 * d_bn.weight.numel() if isinstance(d_bn, nn.BatchNorm2d)
                else (d_conv.bias.numel() if d_conv.bias is not None else 0))
    if not report.loaded:
        pairs = "; ".join(f"{r['source']} {r['source_shape']} vs {r['target']} {r['target_shape']}"
                          for r in report.skipped[:3])
        raise ValueError(f"model.init_encoder: no convolution of {src_name}'s encoder fits {dst_name} ({pairs}, …)")
    return report


def _main() -> None:  # pragma: no cover - a report for docs/REAL.md
    from . import create_model, load_model

    source = load_model("fastdepth_nyu")
    for name in ("speed", "speed_050", "fastdepth", "emtnet_s", "monodepth"):
        try:
            print("\n".join(transfer_encoder(source, create_model(name)).lines()))
        except ValueError as err:
            print(f"{name}: {err}")


if __name__ == "__main__":  # pragma: no cover
    _main()
