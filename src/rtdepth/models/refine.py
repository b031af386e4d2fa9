"""RASE-Net's structure-aware plug-ins: NoEffectSimAM (training-only attention) and SEU (post-hoc).

NoEffectSimAM
-------------
The paper's Eq. (3) and its code listing (Fig. 3) disagree with each other (Eq. 3 inverts the energy ratio;
the listing computes ``4·(delta + eps)`` and never uses the energy it sums). We implement SimAM's own,
published, parameter-free energy attention (Yang et al., ICML 2021), which both are derived from:

    d = (x − μ_hw(x))²,   y = d / (4·(Σ_hw d / (H·W − 1) + λ)) + 0.5,   attended = x · σ(y),   λ = 1e-4

and RASE-Net's residual blend (Eq. 4) with a learnable per-channel α_c ∈ [0, 1] initialised at 1e-6:

    x̂ = (1 − α_c)·x + α_c·attended(x)

In ``eval()`` mode the module returns its input object unchanged (α treated as 0, Eq. 4 with α = 0), so
inference and exported graphs are exactly those of the base model: no extra ONNX nodes.

SEU (Semantic Enhancement Unit, Eqs. 6–8)
-----------------------------------------
    N(D) = (D − min D) / (max D − min D),   F = 1 − N(D)           (6)  foreground prior, 1 = nearest
    M = 1[F > τ]                                                    (7)  foreground mask
    D̂ = D − β·M ⊙ (1 − F)                                          (8)

The paper applies SEU to a relative-depth map whose range is of order 1, so β = 0.3 is 30 % of the map's
range. For metric depth the same β in metres would mean different things at 1 m and at 80 m, so here
``beta_mode="relative"`` (default) scales the correction by the per-image range: D̂ = D − β·(max D − min D)·M⊙N(D),
which is what Eq. 8 does on a min-max normalised map and is invariant to the depth unit; ``beta_mode="absolute"``
uses β in the map's own units (metres), exactly Eq. 8. Min and max are taken per image over all pixels.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

REFINE_CHOICES = ("simam", "seu")


def simam_attention(x: torch.Tensor, lam: float = 1e-4) -> torch.Tensor:
    """SimAM energy attention ``x · σ(d / (4(Σd/(HW−1) + λ)) + 0.5)`` over each channel's H×W positions."""
    if x.ndim != 4:
        raise ValueError(f"simam_attention expects [B,C,H,W], got shape {tuple(x.shape)}")
    n = x.shape[2] * x.shape[3] - 1
    d = (x - x.mean(dim=(2, 3), keepdim=True)).pow(2)
    y = d / (4 * (d.sum(dim=(2, 3), keepdim=True) / max(n, 1) + lam)) + 0.5
    return x * torch.sigmoid(y)


class NoEffectSimAM(nn.Module):
    """Residual, training-only SimAM: ``(1−α_c)x + α_c·SimAM(x)`` when training, identity in ``eval()``."""

    def __init__(self, channels: int, alpha_init: float = 1e-6, lam: float = 1e-4) -> None:
        super().__init__()
        if channels <= 0:
            raise ValueError(f"channels must be positive, got {channels}")
        self.alpha = nn.Parameter(torch.full((1, channels, 1, 1), float(alpha_init)))
        self.lam = lam

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return x
        if x.shape[1] != self.alpha.shape[1]:
            raise ValueError(f"NoEffectSimAM built for {self.alpha.shape[1]} channels, got {x.shape[1]}")
        alpha = self.alpha.clamp(0.0, 1.0)
        return (1 - alpha) * x + alpha * simam_attention(x, self.lam)


def seu(depth: torch.Tensor, tau: float = 0.5, beta: float = 0.3, beta_mode: str = "relative",
        eps: float = 1e-6) -> torch.Tensor:
    """Apply the Semantic Enhancement Unit (Eqs. 6–8) to depth ``[B,1,H,W]`` or ``[H,W]``; see module doc."""
    if beta_mode not in ("relative", "absolute"):
        raise ValueError(f"beta_mode must be 'relative' or 'absolute', got {beta_mode!r}")
    squeeze = depth.ndim == 2
    d = depth[None, None] if squeeze else depth
    if d.ndim != 4:
        raise ValueError(f"seu expects depth [B,1,H,W] or [H,W], got shape {tuple(depth.shape)}")
    flat = d.flatten(1)
    dmin = flat.min(dim=1).values.view(-1, 1, 1, 1)
    dmax = flat.max(dim=1).values.view(-1, 1, 1, 1)
    rng = (dmax - dmin).clamp_min(eps)
    norm = (d - dmin) / rng                       # N(D)
    fg = 1 - norm                                 # F, Eq. 6
    mask = (fg > tau).to(d.dtype)                 # M, Eq. 7
    scale = beta * rng if beta_mode == "relative" else beta
    out = d - scale * mask * (1 - fg)             # Eq. 8
    return out[0, 0] if squeeze else out


class SEU(nn.Module):
    """Module wrapper of :func:`seu` (no parameters)."""

    def __init__(self, tau: float = 0.5, beta: float = 0.3, beta_mode: str = "relative") -> None:
        super().__init__()
        if not 0.0 < tau < 1.0:
            raise ValueError(f"tau must lie in (0, 1), got {tau}")
        if beta < 0:
            raise ValueError(f"beta must be >= 0, got {beta}")
        if beta_mode not in ("relative", "absolute"):
            raise ValueError(f"beta_mode must be 'relative' or 'absolute', got {beta_mode!r}")
        self.tau, self.beta, self.beta_mode = tau, beta, beta_mode

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        return seu(depth, self.tau, self.beta, self.beta_mode)


def check_refine(refine: Sequence[str] | str) -> tuple[str, ...]:
    """Validate a ``refine=[...]`` config value (a single name such as ``"seu"`` is one plug-in)."""
    if isinstance(refine, str):
        refine = (refine,) if refine else ()
    try:
        refine = tuple(refine)
    except TypeError:
        raise TypeError(f"refine must be a list of plug-in names, got {type(refine).__name__}") from None
    bad = [r for r in refine if r not in REFINE_CHOICES]
    if bad:
        raise ValueError(f"unknown refine plug-in(s) {bad}; choose from {list(REFINE_CHOICES)}")
    return refine
