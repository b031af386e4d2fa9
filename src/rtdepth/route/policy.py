"""PolicyNet (MAV-SLAM §4.3, Fig. 3): frame embedding → MLP → action logits over N experts + a scale per expert.

::

    z = (e − μ_e) / σ_e                      (embedding standardised with training statistics, stored buffers)
    h = MLP(z)  ∈ R^{2N}                     (Linear → GELU → … → Linear)
    π(a|s) = softmax(h[:N])_a                (categorical over experts; sampled in training, argmax at inference)
    s_a    = softplus(h[N + a]) + 1e-4       (the positive scale of expert a; bias initialised so s = 1)

At initialisation the action rows of the last layer are zero: π is uniform until GRPO moves it.

The paper projects CLIP's 512-d embedding to N = 3 action logits with an MLP and derives the scale through a
softplus; here the same MLP emits one scale per expert, so that every expert has its own calibration (Eq. 7 is
"for i = 0, 1, 2": a scale per expert).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import torch
import torch.nn.functional as F
from torch import nn

MIN_SCALE = 1e-4


class PolicyNet(nn.Module):
    def __init__(self, embed_dim: int, num_experts: int, hidden: Sequence[int] = (128,), dropout: float = 0.0) -> None:
        super().__init__()
        if embed_dim < 1 or num_experts < 2:
            raise ValueError(f"PolicyNet: need embed_dim >= 1 and num_experts >= 2, got {embed_dim}, {num_experts}")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"PolicyNet: dropout must lie in [0, 1), got {dropout}")
        self.embed_dim, self.num_experts = int(embed_dim), int(num_experts)
        self.hidden, self.dropout = [int(h) for h in hidden], float(dropout)
        layers: list[nn.Module] = []
        cin = self.embed_dim
        for h in self.hidden:
            layers += [nn.Linear(cin, h), nn.GELU()] + ([nn.Dropout(dropout)] if dropout > 0 else [])
            cin = h
        self.body = nn.Sequential(*layers)
        self.head = nn.Linear(cin, 2 * self.num_experts)
        with torch.no_grad():
            self.head.weight[: self.num_experts].zero_()  # π uniform at the start (no prior preference)
            self.head.weight[self.num_experts:].mul_(0.1)
            self.head.bias.zero_()
            self.head.bias[self.num_experts:] = math.log(math.expm1(1.0 - MIN_SCALE))  # softplus⁻¹: s = 1
        self.register_buffer("emb_mean", torch.zeros(self.embed_dim))
        self.register_buffer("emb_std", torch.ones(self.embed_dim))

    def set_normalization(self, embeddings: torch.Tensor) -> None:
        """Store the mean and standard deviation of training embeddings ``[M, D]`` (std floored at 1e-6)."""
        if embeddings.ndim != 2 or embeddings.shape[1] != self.embed_dim:
            raise ValueError(f"PolicyNet: embeddings must be [M, {self.embed_dim}], got {tuple(embeddings.shape)}")
        self.emb_mean.copy_(embeddings.mean(0))
        self.emb_std.copy_(embeddings.std(0).clamp_min(1e-6) if len(embeddings) > 1 else torch.ones(self.embed_dim))

    def forward(self, emb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``emb [B, D]`` → ``(logits [B, N], scales [B, N])``."""
        if not isinstance(emb, torch.Tensor) or emb.ndim != 2 or emb.shape[1] != self.embed_dim:
            got = tuple(emb.shape) if isinstance(emb, torch.Tensor) else type(emb).__name__
            raise ValueError(f"PolicyNet: embedding must be [B, {self.embed_dim}], got {got}")
        h = self.head(self.body((emb - self.emb_mean) / self.emb_std))
        n = self.num_experts
        return h[:, :n], F.softplus(h[:, n:]) + MIN_SCALE

    def config(self) -> dict[str, Any]:
        return {"embed_dim": self.embed_dim, "num_experts": self.num_experts, "hidden": self.hidden,
                "dropout": self.dropout}


def choose_with_default(logits: torch.Tensor, default: int | None = None, margin: float = 0.0) -> torch.Tensor:
    """The expert per frame ``[B]`` from logits ``[B, N]``: the argmax a, unless a ``default`` d is given and
    ``log π(a|s) − log π(d|s) < margin`` (then d). ``default=None`` or ``margin=0`` is the plain argmax."""
    a = logits.argmax(1)
    if default is None:
        return a
    logp = torch.log_softmax(logits.double(), 1)
    gap = logp.gather(1, a[:, None]).squeeze(1) - logp[:, default]
    return torch.where(gap >= margin, a, torch.full_like(a, default))
