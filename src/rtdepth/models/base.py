"""``DepthModel``: the base every rtdepth depth network derives from.

Contract: ``forward(image)`` takes raw RGB in [0, 1], ``[B,3,H,W]``; normalisation happens inside, so an
exported model takes raw RGB. It returns metric depth ``[B,1,h,w]`` in ``[min_depth, max_depth]``, where
``h = H / output_stride``. The network's last layer gives logits z, mapped to depth by

    depth = min_depth + (max_depth − min_depth) · σ(z)

so depth is positive and bounded by construction (smooth, export-friendly). Refinement plug-ins from
RASE-Net are switched on through ``refine=[...]``: ``"simam"`` inserts NoEffectSimAM before the head
(subclasses call ``self.pre_head(features)``), ``"seu"`` applies the SEU to the output depth.
"""

from __future__ import annotations

import os
from abc import ABCMeta, abstractmethod
from pathlib import Path
from typing import Any, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from ..utils import atomic_path, read_json_object, write_json_atomic
from .refine import SEU, NoEffectSimAM, check_refine

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
FORMAT_VERSION = 1


def check_int_tuple(owner: str, name: str, value: Any, length: int, minimum: int = 1) -> tuple[int, ...]:
    """``value`` as a tuple of ``length`` integers ``>= minimum``; else ``ValueError`` naming ``owner`` and ``name``.

    Integral floats (``32.0``) are accepted, fractional ones (``32.5``) and strings are not."""
    try:
        out = tuple(int(v) for v in value)
        ok = len(out) == length and all(o == v and o >= minimum for o, v in zip(out, value))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{owner}: {name} must be {length} integers >= {minimum}, got {value!r}")
    return out


def check_divisible(owner: str, what: str, size: Sequence[int], multiple: int) -> None:
    """Raise ``ValueError`` naming ``owner`` and ``what`` unless both sides of ``size = (H, W)`` divide by
    ``multiple`` (the total downsampling of a network with skip connections)."""
    h, w = int(size[0]), int(size[1])
    if h <= 0 or w <= 0 or h % multiple or w % multiple:
        raise ValueError(f"{owner}: {what} must have H and W divisible by {multiple} (sides multiples of "
                         f"{multiple}: the network downsamples by {multiple}), got H×W = {h}×{w}")


def resize_depth(depth: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize depth ``[B,1,h,w]`` to ``size = (H, W)`` bilinearly (align_corners=False).

    The one resize of predictions used by every command (predict, eval, the runtimes)."""
    if not isinstance(depth, torch.Tensor) or depth.ndim != 4:
        got = tuple(depth.shape) if isinstance(depth, torch.Tensor) else type(depth).__name__
        raise ValueError(f"resize_depth: depth must be a [B,C,h,w] tensor, got {got}")
    size = check_int_tuple("resize_depth", "size (H, W)", size, 2, 1)  # type: ignore[assignment]
    if tuple(depth.shape[-2:]) == size:
        return depth
    return F.interpolate(depth, size=size, mode="bilinear", align_corners=False)


class DepthModel(nn.Module, metaclass=ABCMeta):
    """Base class: normalisation, logits→depth mapping, refine plug-ins, save/load, ``predict``."""

    #: "metric" (metres) or "relative_inverse" (affine-invariant inverse depth, e.g. relative experts)
    output_kind: str = "metric"
    #: input sides must be multiples of this (checked on ``input_size`` and on every ``forward`` input)
    input_multiple: int = 1

    def __init__(
        self,
        *,
        input_size: tuple[int, int],
        output_stride: int,
        min_depth: float,
        max_depth: float,
        refine: Sequence[str] = (),
        seu_tau: float = 0.5,
        seu_beta: float = 0.3,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
    ) -> None:
        super().__init__()
        if not 0 < min_depth < max_depth:
            raise ValueError(f"need 0 < min_depth < max_depth, got min_depth={min_depth}, max_depth={max_depth}")
        owner = type(self).__name__
        self.input_size = check_int_tuple(owner, "input_size (H, W)", input_size, 2, 1)  # type: ignore[assignment]
        if self.input_multiple > 1:
            check_divisible(owner, "input_size", self.input_size, self.input_multiple)
        self.output_stride = int(output_stride)
        self.min_depth = float(min_depth)
        self.max_depth = float(max_depth)
        self.refine = check_refine(refine)
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32).view(1, 3, 1, 1), persistent=False)
        self.pre_head: nn.Module = nn.Identity()
        self.post: nn.Module | None = SEU(seu_tau, seu_beta) if "seu" in self.refine else None
        # set by the registry (create_model) so that save_pretrained can write the config
        self.model_name: str = type(self).__name__.lower()
        self.model_config: dict[str, Any] = {}

    # --- to be used by subclasses -------------------------------------------------------------------
    def init_pre_head(self, channels: int) -> None:
        """Build the pre-head refinement for head inputs of ``channels`` (call once in ``__init__``)."""
        if "simam" in self.refine:
            self.pre_head = NoEffectSimAM(channels)

    @abstractmethod
    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Map normalised RGB ``[B,3,H,W]`` to depth logits ``[B,1,h,w]``. Subclasses implement this."""

    # --- the public contract -------------------------------------------------------------------------
    def normalize(self, image: torch.Tensor) -> torch.Tensor:
        return (image - self.mean) / self.std

    def logits_to_depth(self, z: torch.Tensor) -> torch.Tensor:
        return self.min_depth + (self.max_depth - self.min_depth) * torch.sigmoid(z)

    def check_rgb(self, image: torch.Tensor) -> None:
        """Raise unless ``image`` is a tensor ``[B,3,H,W]`` (any size)."""
        if not isinstance(image, torch.Tensor):
            raise TypeError(f"{self.model_name}: image must be a torch.Tensor, got {type(image).__name__}")
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"{self.model_name}: image must be [B,3,H,W] RGB, got shape {tuple(image.shape)}")

    def check_input(self, image: torch.Tensor) -> None:
        """Raise unless ``image`` is ``[B,3,H,W]`` with H and W multiples of ``input_multiple``."""
        self.check_rgb(image)
        if self.input_multiple > 1:
            check_divisible(self.model_name, "image", tuple(image.shape[-2:]), self.input_multiple)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        self.check_input(image)
        depth = self.logits_to_depth(self.forward_logits(self.normalize(image)))
        if self.post is not None:
            depth = self.post(depth).clamp(self.min_depth, self.max_depth)
        return depth

    @torch.no_grad()
    def predict(self, image: torch.Tensor, resize_input: bool = True) -> torch.Tensor:
        """Depth at the input's resolution: ``[B,3,H,W]`` (or ``[3,H,W]``) in [0,1] → ``[B,1,H,W]`` metres.

        The image is resized to the model's native ``input_size`` (bilinear) when ``resize_input``, the
        prediction resized back to ``H×W`` with :func:`resize_depth`. Runs in eval mode, restoring the mode after.
        """
        if image.ndim == 3:
            image = image[None]
        self.check_rgb(image)  # shape only: the size rule (input_multiple) applies after the resize
        H, W = image.shape[-2:]
        was_training = self.training
        self.eval()
        try:
            param = next(self.parameters(), None)
            x = image.to(device=param.device if param is not None else image.device, dtype=torch.float32)
            if resize_input and (H, W) != self.input_size:
                x = F.interpolate(x, size=self.input_size, mode="bilinear", align_corners=False)
            depth = self(x).float()
            return resize_depth(depth, (H, W))
        finally:
            self.train(was_training)

    # --- persistence (Hugging Face layout: config.json + model.safetensors) ---------------------------
    def config_dict(self) -> dict[str, Any]:
        return {"rtdepth_model": self.model_name, "format_version": FORMAT_VERSION, "config": self.model_config}

    def save_pretrained(self, directory: str | os.PathLike) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into ``directory`` (atomically, file by file)."""
        from safetensors.torch import save_file

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        with atomic_path(directory / WEIGHTS_NAME) as tmp:
            save_file(state, str(tmp), metadata={"rtdepth_model": self.model_name})
        write_json_atomic(directory / CONFIG_NAME, self.config_dict())
        return directory

    def extra_repr(self) -> str:
        return (f"input_size={self.input_size}, output_stride={self.output_stride}, "
                f"depth_range=[{self.min_depth}, {self.max_depth}], refine={list(self.refine)}")


def read_model_config(directory: str | os.PathLike) -> dict[str, Any]:
    """Read and validate a model folder's ``config.json``; errors name the folder and what is wrong."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory}: not a model folder (expected a directory with {CONFIG_NAME} "
                                f"and {WEIGHTS_NAME})")
    cfg_path = directory / CONFIG_NAME
    if not cfg_path.is_file():
        raise FileNotFoundError(f"{cfg_path}: missing; is {directory} a folder written by save_pretrained?")
    cfg = read_json_object(cfg_path)
    if "rtdepth_model" not in cfg or not isinstance(cfg.get("config", {}), dict):
        raise ValueError(f"{cfg_path}: not an rtdepth model config (needs 'rtdepth_model' and a 'config' object)")
    return cfg
