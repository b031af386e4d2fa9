"""EMTNet: efficient mobile transformer network for real-time monocular depth (short paper, §3).

Encoder: a conv stem (two 3×3 stride-2 convs) to 1/4, then four stages of N = (4, 4, 12, 6) blocks —
two of Local Blocks (LB, Eq. 2) and two of Mobile Transformer Blocks (MTB, Eq. 3) — with a 3×3 stride-2
conv + BN "embedding" between stages (half the size, twice the channels). Decoder: DPT-style fusion
(reassemble every stage to one width, fusion blocks of residual conv units with GELU, ×2 upsampling between
them) and a depth head; the output is at 1/4 of the input resolution (``output_stride = 4``).

Blocks, as the paper writes them (B = BatchNorm, G = GELU):

* LB (Eq. 2):   I = Pool(X) + X,   X' = Conv_B(Conv_B,G(I)) + I
  with Pool a 3×3 stride-1 average pool and the two convs 1×1 with hidden width ``mlp_ratio · C``
  (the EfficientFormer Meta4D block the equation is taken from).
* MTB (Eq. 3):  I = MoSA(X) + X,   X' = MoFFN(I) + I           — no LayerNorm anywhere (Fig. 3).
* MoSA (Eqs. 5–6), branch sharing: one projection F^v (1×1 conv + BN) gives V, and Q = V, K = Vᵀ:
      MoSA(X) = P( Softmax(V Vᵀ / √d_k) V + Depthwise(V) ),   V = F^v(X) over the H·W tokens [B, HW, C]
  per head (d_k = ``head_dim``), Depthwise = 3×3 depthwise conv + BN on V laid out as [B, C, H, W], and P
  the output projection, a Ghost module (Fig. 3: "Ghost module is used to replace Linear layer", as in
  MoCoViT from which MoSA comes).
* MoFFN (Eq. 7): y = Ghost(SE(Ghost(x))) + x, hidden width ``mlp_ratio · C``;
      Ghost(x) = Concat[DWConv_B,G(Conv_B,G(x)), Conv_B,G(x)]   (1×1 conv to ⌈out/2⌉, cheap 3×3 depthwise),
      SE: global average pool → 1×1 conv to C/4 → ReLU → 1×1 conv to C → sigmoid gate (Hu et al.).
* ``emtnet_sa`` replaces MoSA by standard multi-head self-attention (separate Q, K, V linear projections,
  heads, an output linear projection; no depthwise branch) — the paper's MTB ablation (Table 5).
* Fusion (Fig. 2): s = RCU₁(Conv3×3(r_j)); s = s + previous (when there is one); s = RCU₂(s); ×2 bilinear
  upsample (between blocks, not after the last); 1×1 projection. r_j = 1×1 reassemble conv C_j → F.
  RCU(x) = x + Conv3×3(GELU(Conv3×3(GELU(x)))).
* Head (DPT's, without its ×2 upsample, since the paper outputs at 1/4): Conv3×3 F→F/2, Conv3×3 F/2→32,
  GELU, Conv1×1 32→1. Its raw output are the logits (DepthModel maps them with min + (max − min)·σ).

Choices where the paper is silent (no public code exists):

* Widths. The paper only says each embedding halves the size and doubles the channels, so the stages are
  (C, 2C, 4C, 8C). An MTB costs ≈ 13.5·C² parameters (MoFFN with hidden 4C: two Ghosts 4C², the SE on 4C
  channels 8C²; MoSA 1.5C²), so the 18 MTBs dominate: C = 40 with decoder width F = 128 (a DPT-like power
  of two) gives 16.72 M parameters, 2.6 % above the paper's 16.3 M (Table 4); C = 48 would give 22.6 M and
  EfficientFormer-L3's (64, 128, 320, 512) 44.1 M. ``mlp_ratio = 4`` (EfficientFormer, ViT),
  ``head_dim = 32`` (EfficientFormer's key dim), so 5 heads at 1/16 and 10 at 1/32.
* Stem: 3×3 s2 conv to C/2 + BN + GELU, 3×3 s2 conv to C + BN + GELU (EfficientFormer's stem with the
  paper's activation; its ablation prefers GELU to ReLU). Embeddings: 3×3 s2 conv + BN.
* Native input: the paper's KITTI training crop 320×1056 (H×W) with the KITTI range 1e-3–80 m
  (Table 4 reports AbsRel on KITTI). Any input whose sides are multiples of 32 works.

``emtnet`` (parameters from ``count_parameters``; resolution at the 320×1056 native input):

    ==============  =========  ========  ==========  ==========
    stage           blocks     channels  resolution  params
    ==============  =========  ========  ==========  ==========
    stem            2 conv s2  20, 40    80×264           7,860
    stage 1         4 LB       40        80×264          52,800
    embed + stage 2 4 LB       80        40×132         236,960
    embed + stage 3 12 MTB     160       20×66        4,372,160
    embed + stage 4 6 MTB      320       10×33        8,865,280
    decoder         4 fusion   128       10×33→80×264 3,094,016
    head            3 conv     64, 32, 1 80×264          92,289
    total                                            16,721,365
    ==============  =========  ========  ==========  ==========

One MTB at 160 channels: MoSA 41,520 + MoFFN 313,200. 37.0 GMACs at 320×1056.
``emtnet_sa`` has 18,965,845 parameters (+2.24 M: 4C² + 4C per block for Q, K, V and the output
projection instead of MoSA's 1.5C² + 19.5C) and 38.5 GMACs; the paper's Table 5 reports the ablation's
AbsRel/RMSE/FPS (MTB 32.55 FPS vs 27.69 without) but no parameter counts. ``emtnet_s``: widths
(24, 48, 96, 192), decoder 64, input 192×640 — 5.73 M parameters, 3.59 GMACs.

Attention is global over all tokens of a stage through ``F.scaled_dot_product_attention`` (no
data-dependent control flow); the model exports to ONNX (MatMul/Softmax) at any fixed input size.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .base import DepthModel, check_int_tuple
from .registry import Variant, register_variants

STAGE_BLOCKS = ("lb", "lb", "mtb", "mtb")
ATTENTIONS = ("mosa", "sa")
KITTI_CROP = (320, 1056)


# --- generic blocks ----------------------------------------------------------------------------------
class ConvBN(nn.Sequential):
    """``Conv2d(k, stride, groups, padding k//2, no bias) → BatchNorm2d [→ act]``: the paper's "Conv_B", and with
    ``act=nn.GELU`` its "Conv_B,G". (Not :class:`rtdepth.models.blocks.ConvBNAct`, MobileNet's TF-padded layer.)"""

    def __init__(self, cin: int, cout: int, kernel_size: int = 1, stride: int = 1, groups: int = 1,
                 act: type[nn.Module] | None = None) -> None:
        layers: list[nn.Module] = [
            nn.Conv2d(cin, cout, kernel_size, stride, kernel_size // 2, groups=groups, bias=False),
            nn.BatchNorm2d(cout),
        ]
        if act is not None:
            layers.append(act())
        super().__init__(*layers)


class GhostModule(nn.Module):
    """Ghost module (Eq. 7): ``Concat[DWConv_B,G(P), P]`` with ``P = Conv_B,G(x)`` a 1×1 conv to ⌈out/2⌉.

    The cheap 3×3 depthwise conv makes as many maps again; the concatenation is cut to ``cout`` channels
    (only matters for odd ``cout``): cheap maps first, as Eq. 7 writes it.
    """

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        if cin <= 0 or cout <= 0:
            raise ValueError(f"GhostModule needs positive channels, got cin={cin}, cout={cout}")
        self.cout = cout
        self.init_channels = math.ceil(cout / 2)
        self.primary = ConvBN(cin, self.init_channels, 1, act=nn.GELU)
        self.cheap = ConvBN(self.init_channels, self.init_channels, 3, groups=self.init_channels, act=nn.GELU)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        p = self.primary(x)
        c = self.cheap(p)[:, : self.cout - self.init_channels]
        return torch.cat([c, p], dim=1)


class SqueezeExcite(nn.Module):
    """SE (Hu et al.): ``x · σ(W₂ ReLU(W₁ mean_hw(x)))``, ``W₁: C → C/r`` with r = 4; gate in (0, 1)."""

    def __init__(self, channels: int, reduction: int = 4) -> None:
        super().__init__()
        hidden = max(1, channels // reduction)
        self.reduce = nn.Conv2d(channels, hidden, 1)
        self.expand = nn.Conv2d(hidden, channels, 1)

    def gate(self, x: torch.Tensor) -> torch.Tensor:
        """The per-channel gate ``[B, C, 1, 1]`` in (0, 1)."""
        s = x.mean(dim=(2, 3), keepdim=True)
        return torch.sigmoid(self.expand(F.relu(self.reduce(s))))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gate(x)


# --- encoder blocks ----------------------------------------------------------------------------------
class LocalBlock(nn.Module):
    """LB (Eq. 2): ``I = Pool(X) + X``; ``X' = Conv_B(Conv_B,G(I)) + I`` (3×3 avg pool, 1×1 convs)."""

    def __init__(self, dim: int, mlp_ratio: float = 4.0) -> None:
        super().__init__()
        hidden = int(dim * mlp_ratio)
        self.pool = nn.AvgPool2d(3, stride=1, padding=1, count_include_pad=False)
        self.mlp = nn.Sequential(ConvBN(dim, hidden, 1, act=nn.GELU), ConvBN(hidden, dim, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        i = self.pool(x) + x
        return self.mlp(i) + i


def _to_tokens(x: torch.Tensor, heads: int) -> torch.Tensor:
    """``[B, C, H, W]`` → ``[B, heads, H·W, C/heads]``."""
    b, c, h, w = x.shape
    # contiguous: SDPA's fast CPU kernel needs a unit stride on the last dim (else it falls back to math)
    return x.reshape(b, heads, c // heads, h * w).transpose(-1, -2).contiguous()


def _from_tokens(t: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """``[B, heads, H·W, d]`` → ``[B, heads·d, H, W]`` (inverse of :func:`_to_tokens`)."""
    b, heads, n, d = t.shape
    return t.transpose(-1, -2).reshape(b, heads * d, h, w)


def attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """``Softmax(Q Kᵀ / √d) V`` (Eq. 4) on ``[B, heads, N, d]``.

    Through ``F.scaled_dot_product_attention``: on CPU its tiled kernel never stores the N×N map (12× faster
    than matmul + softmax for the 1320 tokens of 1/16 at 320×1056), and it exports to ONNX as MatMul/Softmax.
    """
    return F.scaled_dot_product_attention(q, k, v)


class MoSA(nn.Module):
    """Mobile self-attention with branch sharing (Eqs. 5–6): Q = K = V = F^v(X), plus Depthwise(V).

    ``MoSA(X) = P(Softmax(V Vᵀ/√d) V + DW(V))``, per head, over the H·W tokens; P a Ghost module.
    """

    def __init__(self, dim: int, head_dim: int = 32) -> None:
        super().__init__()
        if dim % head_dim:
            raise ValueError(f"MoSA: channels {dim} must be a multiple of head_dim {head_dim}")
        self.heads = dim // head_dim
        self.v = ConvBN(dim, dim, 1)                # the one shared projection F^v
        self.dw = ConvBN(dim, dim, 3, groups=dim)   # depthwise branch on V
        self.proj = GhostModule(dim, dim)

    def qkv(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Q, K, V tokens ``[B, heads, HW, d]`` — all three the same tensor, F^v(X)."""
        v = _to_tokens(self.v(x), self.heads)
        return v, v, v

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        vmap = self.v(x)
        v = _to_tokens(vmap, self.heads)
        out = _from_tokens(attention(v, v, v), h, w) + self.dw(vmap)
        return self.proj(out)


class MultiHeadSelfAttention(nn.Module):
    """Standard multi-head self-attention (the ablation): separate linear Q, K, V, heads, output linear."""

    def __init__(self, dim: int, head_dim: int = 32) -> None:
        super().__init__()
        if dim % head_dim:
            raise ValueError(f"MultiHeadSelfAttention: channels {dim} must be a multiple of head_dim {head_dim}")
        self.heads = dim // head_dim
        self.q = nn.Linear(dim, dim)
        self.k = nn.Linear(dim, dim)
        self.v = nn.Linear(dim, dim)
        self.proj = nn.Linear(dim, dim)

    def _split(self, t: torch.Tensor) -> torch.Tensor:
        b, n, c = t.shape
        return t.reshape(b, n, self.heads, c // self.heads).transpose(1, 2)

    def qkv(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Q, K, V tokens ``[B, heads, HW, d]`` from three separate projections."""
        t = x.flatten(2).transpose(1, 2)
        return self._split(self.q(t)), self._split(self.k(t)), self._split(self.v(t))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        o = attention(*self.qkv(x)).transpose(1, 2).reshape(b, h * w, c)
        return self.proj(o).transpose(1, 2).reshape(b, c, h, w)


class MoFFN(nn.Module):
    """Mobile FFN (Eq. 7): ``Ghost(SE(Ghost(x))) + x`` with hidden width ``mlp_ratio · C``."""

    def __init__(self, dim: int, mlp_ratio: float = 4.0) -> None:
        super().__init__()
        hidden = int(dim * mlp_ratio)
        self.ghost1 = GhostModule(dim, hidden)
        self.se = SqueezeExcite(hidden)
        self.ghost2 = GhostModule(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.ghost2(self.se(self.ghost1(x))) + x


class MobileTransformerBlock(nn.Module):
    """MTB (Eq. 3): ``I = Attn(X) + X``; ``X' = MoFFN(I)`` (MoFFN holds the second residual). No LayerNorm."""

    def __init__(self, dim: int, mlp_ratio: float = 4.0, head_dim: int = 32, attention: str = "mosa") -> None:
        super().__init__()
        if attention not in ATTENTIONS:
            raise ValueError(f"attention must be one of {ATTENTIONS}, got {attention!r}")
        self.attn = MoSA(dim, head_dim) if attention == "mosa" else MultiHeadSelfAttention(dim, head_dim)
        self.ffn = MoFFN(dim, mlp_ratio)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.ffn(self.attn(x) + x)


# --- decoder -----------------------------------------------------------------------------------------
class ResidualConvUnit(nn.Module):
    """DPT's RCU with GELU: ``x + Conv3×3(GELU(Conv3×3(GELU(x))))`` (convs with bias, no BN, as DPT)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(dim, dim, 3, padding=1)
        self.conv2 = nn.Conv2d(dim, dim, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv2(F.gelu(self.conv1(F.gelu(x))))


class FusionBlock(nn.Module):
    """Fusion module (Fig. 2): conv (same width) → RCU → + previous → RCU → ×2 upsample → 1×1 projection."""

    def __init__(self, dim: int, upsample: bool) -> None:
        super().__init__()
        self.conv = nn.Conv2d(dim, dim, 3, padding=1, bias=False)
        self.rcu1 = ResidualConvUnit(dim)
        self.rcu2 = ResidualConvUnit(dim)
        self.upsample = upsample
        self.proj = nn.Conv2d(dim, dim, 1)

    def forward(self, skip: torch.Tensor, previous: torch.Tensor | None = None) -> torch.Tensor:
        s = self.rcu1(self.conv(skip))
        if previous is not None:
            s = s + previous
        s = self.rcu2(s)
        if self.upsample:
            s = F.interpolate(s, scale_factor=2.0, mode="bilinear", align_corners=True)
        return self.proj(s)


class EMTNet(DepthModel):
    """EMTNet (see the module docstring): RGB ``[B,3,H,W]`` → depth ``[B,1,H/4,W/4]``; H, W multiples of 32."""

    input_multiple = 32  # a stride-4 stem and three stride-2 embeddings

    def __init__(
        self,
        *,
        widths: Sequence[int] = (40, 80, 160, 320),
        depths: Sequence[int] = (4, 4, 12, 6),
        decoder_width: int = 128,
        mlp_ratio: float = 4.0,
        head_dim: int = 32,
        attention: str = "mosa",
        input_size: Sequence[int] = KITTI_CROP,
        min_depth: float = 1e-3,
        max_depth: float = 80.0,
        refine: Sequence[str] = (),
    ) -> None:
        widths = check_int_tuple("EMTNet", "widths", widths, 4)
        depths = check_int_tuple("EMTNet", "depths", depths, 4)
        if decoder_width < 2 or decoder_width % 2:
            raise ValueError(f"EMTNet: decoder_width must be an even integer >= 2, got {decoder_width}")
        if mlp_ratio <= 0:
            raise ValueError(f"EMTNet: mlp_ratio must be positive, got {mlp_ratio}")
        if attention not in ATTENTIONS:
            raise ValueError(f"EMTNet: attention must be one of {ATTENTIONS}, got {attention!r}")
        if not isinstance(head_dim, int) or head_dim < 1:
            raise ValueError(f"EMTNet: head_dim must be a positive integer, got {head_dim!r}")
        for j in (2, 3):
            if widths[j] % head_dim:
                raise ValueError(f"EMTNet: widths[{j}] = {widths[j]} must be a multiple of head_dim {head_dim}")
        if widths[0] < 2:
            raise ValueError(f"EMTNet: widths[0] must be >= 2 (the stem halves it), got {widths[0]}")
        super().__init__(input_size=input_size, output_stride=4, min_depth=min_depth,
                         max_depth=max_depth, refine=refine)
        self.stem = nn.Sequential(ConvBN(3, widths[0] // 2, 3, 2, act=nn.GELU),
                                  ConvBN(widths[0] // 2, widths[0], 3, 2, act=nn.GELU))
        self.embeds = nn.ModuleList([nn.Identity()] + [
            ConvBN(widths[j - 1], widths[j], 3, 2) for j in range(1, 4)])
        self.stages = nn.ModuleList()
        for kind, dim, n in zip(STAGE_BLOCKS, widths, depths):
            if kind == "lb":
                blocks = [LocalBlock(dim, mlp_ratio) for _ in range(n)]
            else:
                blocks = [MobileTransformerBlock(dim, mlp_ratio, head_dim, attention) for _ in range(n)]
            self.stages.append(nn.Sequential(*blocks))
        f = decoder_width
        self.reassemble = nn.ModuleList([nn.Conv2d(c, f, 1, bias=False) for c in widths])
        # fusion[j] fuses stage j; fusion[3] (1/32) runs first; only fusion[0] (1/4) does not upsample
        self.fusion = nn.ModuleList([FusionBlock(f, upsample=j > 0) for j in range(4)])
        self.init_pre_head(f)
        self.head = nn.Sequential(
            nn.Conv2d(f, f // 2, 3, padding=1),
            nn.Conv2d(f // 2, 32, 3, padding=1),
            nn.GELU(),
            nn.Conv2d(32, 1, 1),
        )
        self.apply(_init_weights)

    def encode(self, x: torch.Tensor) -> list[torch.Tensor]:
        """The four stage outputs at 1/4, 1/8, 1/16, 1/32 of the (normalised) input."""
        feats = []
        x = self.stem(x)
        for embed, stage in zip(self.embeds, self.stages):
            x = stage(embed(x))
            feats.append(x)
        return feats

    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        feats = self.encode(x)
        r = [proj(f) for proj, f in zip(self.reassemble, feats)]
        y = self.fusion[3](r[3])
        for j in (2, 1, 0):
            y = self.fusion[j](r[j], y)
        return self.head(self.pre_head(y))


def _init_weights(m: nn.Module) -> None:
    """ViT-style init for linear layers (truncated normal, std 0.02); convs keep PyTorch's default."""
    if isinstance(m, nn.Linear):
        nn.init.trunc_normal_(m.weight, std=0.02)
        if m.bias is not None:
            nn.init.zeros_(m.bias)


# --- registered variants (data, not code): the defaults that differ from ``EMTNet``'s --------------------
VARIANTS = {
    "emtnet": Variant("EMTNet with MoSA (16.72 M parameters), KITTI crop 320×1056, 1e-3–80 m, output at 1/4.",
                      fixed={"attention": "mosa"}),
    "emtnet_sa": Variant("The MTB ablation: EMTNet with standard multi-head self-attention instead of MoSA "
                         "(18.97 M parameters).", fixed={"attention": "sa"}),
    "emtnet_s": Variant("Narrow EMTNet for the CPU: widths (24, 48, 96, 192), decoder 64, KITTI 192×640 input "
                        "(5.7 M params).", fixed={"attention": "mosa"},
                        defaults={"widths": (24, 48, 96, 192), "decoder_width": 64, "input_size": (192, 640)}),
}
register_variants(EMTNet, VARIANTS)
