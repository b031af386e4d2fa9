"""Frame embeddings for the policy (the state s of Eqs. 4–6): CLIP image features, or a built-in encoder.

Backends, chosen by ``spec["kind"]`` (a router folder stores the spec, so it rebuilds the same embedder):

* ``clip`` — the paper's: CLIP's projected image embedding (``image_embeds``, 512-d for ViT-B/32), L2-normalised,
  through ``transformers.CLIPVisionModelWithProjection`` from a local folder or a hub id (``weights``). A full
  CLIP checkpoint (``CLIPModel``) loads too (its ``vision_model.*`` and ``visual_projection.*`` weights).
  Preprocessing as ``CLIPImageProcessor``, in torch: bicubic resize of the shorter side to the model's
  ``image_size`` (antialiased), centre crop to ``image_size``², CLIP mean/std (or those of the folder's
  ``preprocessor_config.json``).
* ``encoder`` — needs no download: the frozen encoder of a trained rtdepth model (``model``: an asset name or a
  path; anything with an ``encoder`` module and ``normalize``, e.g. SPEED, FastDepth), run at ``input_size``
  (default: the model's own); its deepest feature map ``[B,C,h,w]`` is pooled to mean and standard deviation
  per channel → ``2C`` values. With ``image_stats`` (default on) eight image statistics are appended, cheap
  cues of degradation that a depth encoder learns to ignore: per-channel mean and standard deviation of RGB,
  mean gradient magnitude (sharpness), and mean absolute Laplacian residual (noise).

Every embedder is a frozen ``nn.Module``: ``forward(image [B,3,H,W] in [0,1]) → [B, dim]``, ``spec()``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F

from ..models.predict import resize_image
from torch import nn

CLIP_MEAN = (0.48145466, 0.4578275, 0.40821073)
CLIP_STD = (0.26862954, 0.26130258, 0.27577711)
EMBEDDERS = ("clip", "encoder")


def _check_image(owner: str, image: torch.Tensor) -> None:
    if not isinstance(image, torch.Tensor) or image.ndim != 4 or image.shape[1] != 3:
        got = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise ValueError(f"{owner}: image must be a [B,3,H,W] RGB tensor, got {got}")


def image_statistics(image: torch.Tensor) -> torch.Tensor:
    """Eight statistics ``[B, 8]`` of RGB ``[B,3,H,W]``: mean and std of each channel, mean |∇I| of the grey image
    (central differences), mean |I − 3×3 box(I)| (a high-frequency noise cue)."""
    _check_image("image_statistics", image)
    flat = image.flatten(2)
    grey = image.mean(1, keepdim=True)
    gx = grey[..., :, 2:] - grey[..., :, :-2]
    gy = grey[..., 2:, :] - grey[..., :-2, :]
    grad = 0.5 * (gx[..., 1:-1, :].abs() + gy[..., :, 1:-1].abs())
    box = F.avg_pool2d(F.pad(grey, (1, 1, 1, 1), mode="replicate"), 3, 1)
    resid = (grey - box).abs()
    return torch.cat([flat.mean(2), flat.std(2), grad.flatten(1).mean(1, keepdim=True),
                      resid.flatten(1).mean(1, keepdim=True)], dim=1)


class EncoderEmbedder(nn.Module):
    """Pooled features of a frozen rtdepth encoder (+ image statistics); see the module docstring."""

    def __init__(self, model: str, input_size: tuple[int, int] | None = None, image_stats: bool = True,
                 base: Path | None = None) -> None:
        super().__init__()
        from .experts import load_expert

        expert = load_expert(model, base=base)
        net = expert.model
        if not isinstance(getattr(net, "encoder", None), nn.Module) or not hasattr(net, "normalize"):
            raise ValueError(f"embedding model {model!r}: {type(net).__name__} has no 'encoder' module to pool "
                             f"(use an rtdepth SPEED / FastDepth-style model, or kind: clip)")
        self.model_ref = str(model)
        self.net = net.eval()
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.input_size = tuple(int(v) for v in (input_size or expert.input_size))
        self.image_stats = bool(image_stats)
        with torch.no_grad():
            feat = self._features(torch.zeros(1, 3, *self.input_size))
        self.dim = int(feat.shape[1]) * 2 + (8 if self.image_stats else 0)

    def _features(self, x: torch.Tensor) -> torch.Tensor:
        out = self.net.encoder(self.net.normalize(x))
        while isinstance(out, (tuple, list)):
            out = out[0]
        if not isinstance(out, torch.Tensor) or out.ndim != 4:
            raise ValueError(f"embedding model {self.model_ref!r}: its encoder must return a [B,C,h,w] feature map")
        return out

    @torch.no_grad()
    def forward(self, image: torch.Tensor) -> torch.Tensor:
        _check_image("EncoderEmbedder", image)
        x = resize_image(image.float(), self.input_size)
        f = self._features(x).flatten(2)
        parts = [f.mean(2), f.std(2)]
        if self.image_stats:
            parts.append(image_statistics(x))
        return torch.cat(parts, dim=1)

    def train(self, mode: bool = True) -> "EncoderEmbedder":  # frozen: BatchNorm statistics never update
        super().train(mode)
        self.net.eval()
        return self

    def spec(self) -> dict[str, Any]:
        return {"kind": "encoder", "model": self.model_ref, "input_size": list(self.input_size),
                "image_stats": self.image_stats}


class CLIPEmbedder(nn.Module):
    """CLIP image embedding through ``transformers`` (see the module docstring)."""

    def __init__(self, weights: str, base: Path | None = None) -> None:
        super().__init__()
        try:
            from transformers import CLIPVisionModelWithProjection
        except ImportError as err:  # pragma: no cover - transformers is in the [hf] extra
            raise ImportError("the clip embedding needs transformers: pip install 'rtdepth[hf]'") from err
        self.weights = str(weights)
        path = Path(weights)
        if not path.is_absolute() and base is not None and (base / path).is_dir():
            path = base / path
        source = str(path) if path.is_dir() else self.weights
        try:
            self.model = CLIPVisionModelWithProjection.from_pretrained(source).eval()
        except OSError as err:
            raise FileNotFoundError(
                f"clip weights {self.weights!r}: not a local folder with config.json + model weights, and not "
                f"loadable from the hub here (offline?); put a CLIP checkpoint (e.g. openai/clip-vit-base-patch32) "
                f"into a folder and pass its path ({err})") from None
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.image_size = int(self.model.config.image_size)
        mean, std = CLIP_MEAN, CLIP_STD
        pre = path / "preprocessor_config.json" if path.is_dir() else None
        if pre is not None and pre.is_file():
            cfg = json.loads(pre.read_text())
            mean, std = tuple(cfg.get("image_mean", mean)), tuple(cfg.get("image_std", std))
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.dim = int(self.model.config.projection_dim)
        self.input_size = (self.image_size, self.image_size)

    def preprocess(self, image: torch.Tensor) -> torch.Tensor:
        """Shorter side → image_size (bicubic, antialiased), centre crop image_size², CLIP normalisation."""
        _check_image("CLIPEmbedder", image)
        H, W = image.shape[-2:]
        s = self.image_size / min(H, W)
        h, w = max(self.image_size, round(H * s)), max(self.image_size, round(W * s))
        x = F.interpolate(image.float(), size=(h, w), mode="bicubic", align_corners=False, antialias=True)
        top, left = (h - self.image_size) // 2, (w - self.image_size) // 2
        x = x[..., top:top + self.image_size, left:left + self.image_size].clamp(0, 1)
        return (x - self.mean) / self.std

    @torch.no_grad()
    def forward(self, image: torch.Tensor) -> torch.Tensor:
        emb = self.model(pixel_values=self.preprocess(image)).image_embeds
        return F.normalize(emb.float(), dim=-1)

    def spec(self) -> dict[str, Any]:
        return {"kind": "clip", "weights": self.weights}


def build_embedder(spec: dict[str, Any], base: Path | None = None) -> nn.Module:
    """An embedder from its spec (``{"kind": "encoder", "model": …}`` or ``{"kind": "clip", "weights": …}``)."""
    if not isinstance(spec, dict) or spec.get("kind") not in EMBEDDERS:
        raise ValueError(f"embedding: kind must be one of {list(EMBEDDERS)}, got {spec!r}")
    kind = spec["kind"]
    if kind == "clip":
        if not spec.get("weights"):
            raise ValueError("embedding: kind clip needs 'weights' (a local folder or a hub id)")
        return CLIPEmbedder(os.fspath(spec["weights"]), base=base)
    if not spec.get("model"):
        raise ValueError("embedding: kind encoder needs 'model' (an rtdepth model folder or asset name)")
    size = spec.get("input_size")
    return EncoderEmbedder(os.fspath(spec["model"]), tuple(size) if size else None,
                           bool(spec.get("image_stats", True)), base=base)
