"""The two small networks of the front-end (PyTorch; exported to ONNX for the per-frame path).

- :class:`AssessorNet`: a strided CNN on the full frame → class logits over its labels (clean + kinds) and a
  regressed severity. Full-resolution first layer (noise, JPEG blocks and rain streaks live in the highest
  frequencies), global mean + standard-deviation pooling (haze and low light are global statistics). The
  unstrided layers at the two coarse levels are full 3×3 convolutions (``extra="full"``, ``assessor_tiny``)
  or depthwise-separable ones (``extra="separable"``, ``assessor_fast``: 9 + C instead of 9·C weights per
  output channel, the strided layers unchanged, so a ``tiny`` model's strided weights initialise it).
- :class:`RestorerNet`: an all-in-one restorer in the spirit of InstructIR: a small encoder–decoder whose
  blocks are modulated by the degradation, ``h ← h·(1 + γ(c)) + β(c)`` (FiLM), where the condition ``c`` is
  the assessor's class probabilities and severity/5; the network predicts a residual, ``y = x + f(x, c)``.

Variants are data (``ASSESSOR_VARIANTS``, ``RESTORER_VARIANTS``); inputs are raw RGB in [0,1], ``[B,3,H,W]``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

#: the labels of the shipped networks' outputs, in order; a model folder's ``config.json`` names its own
#: (``"labels"``), and a folder from before it did has these
LEGACY_LABELS: tuple[str, ...] = ("clean", "noise", "motion_blur", "defocus", "low_light", "haze", "rain", "jpeg")
#: the condition vector of the restorer: one probability per label, then severity / 5
COND_DIM = len(LEGACY_LABELS) + 1


@dataclass(frozen=True)
class AssessorConfig:
    widths: tuple[int, ...] = (16, 32, 48, 64)
    num_classes: int = len(LEGACY_LABELS)
    extra: str = "full"      # the unstrided layer at levels >= 2: "full" 3×3 conv or "separable" dw 3×3 + pw 1×1

    def __post_init__(self) -> None:
        if self.extra not in ("full", "separable"):
            raise ValueError(f"AssessorConfig.extra must be 'full' or 'separable', got {self.extra!r}")


@dataclass(frozen=True)
class RestorerConfig:
    width: int = 24          # channels at 1/2 resolution
    deep_width: int = 48     # channels at 1/4 resolution
    deep_blocks: int = 3
    embed: int = 64
    cond_dim: int = COND_DIM


ASSESSOR_VARIANTS = {"assessor_tiny": AssessorConfig(), "assessor_fast": AssessorConfig(extra="separable")}
RESTORER_VARIANTS = {"restorer_film": RestorerConfig()}


def _conv_bn_relu(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def _separable(c: int) -> nn.Sequential:
    """Depthwise 3×3 → BN → ReLU → pointwise 1×1 → BN → ReLU (MobileNet's block, stride 1)."""
    return nn.Sequential(nn.Conv2d(c, c, 3, 1, 1, groups=c, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True),
                         nn.Conv2d(c, c, 1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True))


class AssessorNet(nn.Module):
    """Strided 3×3 CNN → [mean, std] pooled features → (logits ``[B, C]``, severity ``[B]`` in [0, 5])."""

    def __init__(self, config: AssessorConfig = AssessorConfig()) -> None:
        super().__init__()
        self.config = config
        layers, cin = [], 3
        for i, w in enumerate(config.widths):
            layers.append(_conv_bn_relu(cin, w, 2))
            if i >= 2:  # one extra unstrided layer at the coarse levels
                layers.append(_conv_bn_relu(w, w, 1) if config.extra == "full" else _separable(w))
            cin = w
        self.features = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(2 * cin, 64), nn.ReLU(inplace=True), nn.Linear(64, config.num_classes + 1))
        self.register_buffer("mean", torch.tensor([0.45, 0.45, 0.45]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1))

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.features((image - self.mean) / self.std)
        mu = h.mean(dim=(2, 3))
        sd = (h.pow(2).mean(dim=(2, 3)) - mu.pow(2)).clamp_min(1e-6).sqrt()
        out = self.head(torch.cat([mu, sd], dim=1))
        return out[:, :-1], 5.0 * torch.sigmoid(out[:, -1])


class FiLMBlock(nn.Module):
    """Depthwise-separable residual block, modulated: ``h + pw(dw(act(film(pw(dw(h))))))``."""

    def __init__(self, c: int, embed: int) -> None:
        super().__init__()
        self.dw1 = nn.Conv2d(c, c, 3, 1, 1, groups=c)
        self.pw1 = nn.Conv2d(c, c, 1)
        self.dw2 = nn.Conv2d(c, c, 3, 1, 1, groups=c)
        self.pw2 = nn.Conv2d(c, c, 1)
        self.film = nn.Linear(embed, 2 * c)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, h: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.film(e).unsqueeze(-1).unsqueeze(-1).chunk(2, dim=1)
        y = self.pw1(self.dw1(h))
        y = F.relu(y * (1 + gamma) + beta)
        return h + self.pw2(self.dw2(y))


class RestorerNet(nn.Module):
    """Condition-modulated encoder–decoder at 1/2 and 1/4 resolution (4×4 stride-2 conv in, transposed out)."""

    def __init__(self, config: RestorerConfig = RestorerConfig()) -> None:
        super().__init__()
        self.config = config
        c, d = config.width, config.deep_width
        self.embed = nn.Sequential(nn.Linear(config.cond_dim, config.embed), nn.ReLU(),
                                   nn.Linear(config.embed, config.embed), nn.ReLU())
        self.inp = nn.Conv2d(3, c, 4, 2, 1)
        self.enc = FiLMBlock(c, config.embed)
        self.down = nn.Conv2d(c, d, 3, 2, 1)
        self.deep = nn.ModuleList(FiLMBlock(d, config.embed) for _ in range(config.deep_blocks))
        self.up = nn.ConvTranspose2d(d, c, 2, 2)
        self.dec = FiLMBlock(c, config.embed)
        self.out = nn.ConvTranspose2d(c, 3, 4, 2, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, image: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        e = self.embed(cond)
        h1 = self.enc(self.inp(image), e)
        h = self.down(h1)
        for blk in self.deep:
            h = blk(h, e)
        h = self.up(h) + h1
        h = self.dec(h, e)
        return (image + self.out(h)).clamp(0.0, 1.0)


def net_config_json(config: AssessorConfig | RestorerConfig) -> dict:
    d = asdict(config)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
