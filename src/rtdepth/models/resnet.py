"""ResNet encoders (He et al. 2016) written here, with torchvision's layer naming, for depth decoders.

No torchvision: ``BasicBlock`` (ResNet-18/34) and ``Bottleneck`` (ResNet-50/101/152, stride on the 3×3 conv,
"ResNet v1.5" as torchvision) are implemented below with the names ``conv1, bn1, relu, maxpool,
layer1..layer4`` and, inside blocks, ``conv1, bn1, conv2, bn2[, conv3, bn3], downsample.0/1``, so a
torchvision ImageNet state dict loads with :func:`load_resnet_weights` (its ``fc`` classifier is dropped).

Parameter counts (torchvision's, minus the 1000-class ``fc``): ResNet-18 11,176,512; ResNet-34 21,284,672;
ResNet-50 23,508,032; ResNet-101 42,500,160; ResNet-152 58,143,808.

``ResNetEncoder.forward`` returns five feature maps, as monodepth2's encoder:
``[relu(bn1(conv1 x)) at 1/2, layer1 at 1/4, layer2 at 1/8, layer3 at 1/16, layer4 at 1/32]``.
"""

from __future__ import annotations

from typing import Mapping

import torch
from torch import nn

#: blocks per stage and block type for each supported depth
RESNET_LAYERS: dict[int, tuple[str, tuple[int, int, int, int]]] = {
    18: ("basic", (2, 2, 2, 2)),
    34: ("basic", (3, 4, 6, 3)),
    50: ("bottleneck", (3, 4, 6, 3)),
    101: ("bottleneck", (3, 4, 23, 3)),
    152: ("bottleneck", (3, 8, 36, 3)),
}


def conv3x3(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride, 1, bias=False)


def conv1x1(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 1, stride, bias=False)


class BasicBlock(nn.Module):
    """``relu(bn2(conv2(relu(bn1(conv1 x)))) + downsample(x))`` with two 3×3 convs."""

    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = conv3x3(inplanes, planes, stride)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = conv3x3(planes, planes)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    """1×1 reduce → 3×3 (carries the stride) → 1×1 expand ×4, plus the (projected) identity, then ReLU."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1, downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = conv1x1(inplanes, planes)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = conv3x3(planes, planes, stride)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = conv1x1(planes, planes * self.expansion)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


class ResNetEncoder(nn.Module):
    """ResNet-``num_layers`` without its classifier; ``forward`` gives the five monodepth2 features."""

    def __init__(self, num_layers: int = 18) -> None:
        super().__init__()
        if num_layers not in RESNET_LAYERS:
            raise ValueError(f"ResNetEncoder: num_layers must be one of {sorted(RESNET_LAYERS)}, got {num_layers!r}")
        kind, blocks = RESNET_LAYERS[num_layers]
        block = BasicBlock if kind == "basic" else Bottleneck
        self.num_layers = num_layers
        self.inplanes = 64
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = self._make_layer(block, 64, blocks[0])
        self.layer2 = self._make_layer(block, 128, blocks[1], stride=2)
        self.layer3 = self._make_layer(block, 256, blocks[2], stride=2)
        self.layer4 = self._make_layer(block, 512, blocks[3], stride=2)
        #: channels of the five features returned by ``forward``
        self.num_ch_enc = (64,) + tuple(p * block.expansion for p in (64, 128, 256, 512))
        for m in self.modules():  # torchvision's initialisation
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def _make_layer(self, block: type[BasicBlock] | type[Bottleneck], planes: int, n: int,
                    stride: int = 1) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.inplanes != planes * block.expansion:
            downsample = nn.Sequential(conv1x1(self.inplanes, planes * block.expansion, stride),
                                       nn.BatchNorm2d(planes * block.expansion))
        layers = [block(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes * block.expansion
        layers += [block(self.inplanes, planes) for _ in range(1, n)]
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        f0 = self.relu(self.bn1(self.conv1(x)))
        f1 = self.layer1(self.maxpool(f0))
        f2 = self.layer2(f1)
        f3 = self.layer3(f2)
        f4 = self.layer4(f3)
        return [f0, f1, f2, f3, f4]


#: keys of a torchvision classification state dict that an encoder does not have
CLASSIFIER_KEYS = ("fc.weight", "fc.bias")


def load_resnet_weights(model: nn.Module, state_dict: Mapping[str, torch.Tensor]) -> list[str]:
    """Load a torchvision-style ResNet state dict into ``model``'s ResNet encoder.

    ``model`` is a :class:`ResNetEncoder` or a model holding one as ``model.encoder`` (e.g. ``monodepth``).
    Keys may carry a ``module.`` (DataParallel) or ``encoder.`` prefix; the classifier ``fc.*`` is dropped.
    Every encoder tensor must be present with the right shape, else a ``ValueError`` names the keys.
    Returns the keys that were ignored. Example (with torchvision installed elsewhere)::

        sd = torchvision.models.resnet18(weights="IMAGENET1K_V1").state_dict()
        load_resnet_weights(create_model("monodepth"), sd)
    """
    encoder = model if isinstance(model, ResNetEncoder) else getattr(model, "encoder", None)
    if not isinstance(encoder, ResNetEncoder):
        raise TypeError(f"load_resnet_weights: expected a ResNetEncoder or a model with a ResNetEncoder "
                        f"`.encoder`, got {type(model).__name__}")
    if not isinstance(state_dict, Mapping):
        raise TypeError(f"load_resnet_weights: state_dict must be a mapping, got {type(state_dict).__name__}")
    own = encoder.state_dict()
    loaded: dict[str, torch.Tensor] = {}
    ignored: list[str] = []
    for key, value in state_dict.items():
        name = key
        for prefix in ("module.", "encoder."):
            if name.startswith(prefix):
                name = name[len(prefix):]
        if name in CLASSIFIER_KEYS:
            ignored.append(key)
            continue
        if name not in own:
            raise ValueError(f"load_resnet_weights: key {key!r} is not in the ResNet-{encoder.num_layers} "
                             f"encoder (is it a ResNet state dict of this depth?)")
        if tuple(value.shape) != tuple(own[name].shape):
            raise ValueError(f"load_resnet_weights: {key!r} has shape {tuple(value.shape)}, the "
                             f"ResNet-{encoder.num_layers} encoder expects {tuple(own[name].shape)}")
        loaded[name] = value
    missing = sorted(set(own) - set(loaded))
    if missing:
        raise ValueError(f"load_resnet_weights: state dict lacks {len(missing)} encoder tensor(s), e.g. "
                         f"{missing[:5]}")
    encoder.load_state_dict(loaded, strict=True)
    return ignored
