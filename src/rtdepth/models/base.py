"""``DepthModel``: the base every rtdepth depth network derives from.

Contract: ``forward(image)`` takes raw RGB in [0, 1], ``[B,3,H,W]``; normalisation happens inside, so an
exported model takes raw RGB. It returns metric depth ``[B,1,h,w]`` in ``[min_depth, max_depth]``, where
``h = H / output_stride``. The network's last layer (a conv to one channel, no normalisation after it) gives
a logit z, mapped to depth by the model's ``depth_map`` (a config option of every real-time model):

* ``log_sigmoid`` (default): ``d = exp(log d_min + (log d_max − log d_min)·σ(z))`` — uniform in log depth, so
  a unit of z is the same *relative* change at 0.5 m and at 80 m (∂log d/∂z = L·σ(1−σ), L = log(d_max/d_min));
* ``sigmoid`` (the first rtdepth releases; configs without ``depth_map`` load with it):
  ``d = d_min + (d_max − d_min)·σ(z)`` — uniform in metres, so near depths get a vanishing share of z's range
  (for 0.5–80 m, all of 0.5–5 m lies in σ ∈ [0, 0.057]);
* ``linear``: ``d = clamp(z, d_min, d_max)`` — SPEED's paper head (a linear 3×3 conv regressing metres).

The head's bias b starts at the inverse map of an initial depth d₀ (:func:`depth_to_logit`), so that the
untrained network outputs ≈ d₀ everywhere: by default the range's median in the map's own space (√(d_min·d_max)
for ``log_sigmoid``, (d_min + d_max)/2 for ``sigmoid``); :meth:`DepthModel.init_output` sets another d₀ (the
trainer uses the training set's median depth). Refinement plug-ins from RASE-Net are switched on through
``refine=[...]``: ``"simam"`` inserts NoEffectSimAM before the head (subclasses call
``self.pre_head(features)``), ``"seu"`` applies the SEU to the output depth.
"""

from __future__ import annotations

import functools
import math
import os
from abc import ABCMeta, abstractmethod
from pathlib import Path
from typing import Any, Sequence

import torch
from torch import nn

from ..utils import atomic_path, read_json_object, write_json_atomic
from ..data.camera import Camera, make_camera
from .canonical import from_canonical
from .predict import predict_batch
from .refine import SEU, NoEffectSimAM, check_refine
from .tags import model_tags

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
#: 2: ``config.depth_map`` is always written; version-1 folders (no ``depth_map``) used ``sigmoid``
FORMAT_VERSION = 2
DEPTH_MAPS = ("log_sigmoid", "sigmoid", "linear")
DEFAULT_DEPTH_MAP = "log_sigmoid"
LEGACY_DEPTH_MAP = "sigmoid"


def check_depth_map(kind: str) -> str:
    if kind not in DEPTH_MAPS:
        raise ValueError(f"depth_map must be one of {list(DEPTH_MAPS)}, got {kind!r}")
    return kind


def logits_to_depth(z: torch.Tensor, min_depth: float, max_depth: float, kind: str = DEFAULT_DEPTH_MAP
                    ) -> torch.Tensor:
    """Map logits ``z`` to depth in ``[min_depth, max_depth]`` by ``kind`` (see the module docstring)."""
    if kind == "log_sigmoid":
        lo = math.log(min_depth)
        return torch.exp(lo + (math.log(max_depth) - lo) * torch.sigmoid(z))
    if kind == "sigmoid":
        return min_depth + (max_depth - min_depth) * torch.sigmoid(z)
    if kind == "linear":
        return z.clamp(min_depth, max_depth)
    raise ValueError(f"depth_map must be one of {list(DEPTH_MAPS)}, got {kind!r}")


def depth_to_logit(depth: float, min_depth: float, max_depth: float, kind: str = DEFAULT_DEPTH_MAP) -> float:
    """The logit z with ``logits_to_depth(z) = depth`` (``depth`` clipped 0.1 % inside the range first)."""
    check_depth_map(kind)
    if kind == "linear":
        return float(min(max(depth, min_depth), max_depth))
    if kind == "log_sigmoid":
        t = (math.log(depth) - math.log(min_depth)) / (math.log(max_depth) - math.log(min_depth))
    else:
        t = (depth - min_depth) / (max_depth - min_depth)
    t = min(max(t, 1e-3), 1 - 1e-3)
    return math.log(t / (1 - t))


def range_median(min_depth: float, max_depth: float, kind: str = DEFAULT_DEPTH_MAP) -> float:
    """The depth at the middle of the map's own scale: √(d_min·d_max) for ``log_sigmoid``, else the mean."""
    check_depth_map(kind)
    return math.sqrt(min_depth * max_depth) if kind == "log_sigmoid" else 0.5 * (min_depth + max_depth)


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


class DepthModel(nn.Module, metaclass=ABCMeta):
    """Base class: normalisation, logits→depth mapping, refine plug-ins, save/load, ``predict``."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Wrap each subclass's ``__init__`` so that ``_after_init`` (the head's bias) runs once the concrete
        class's ``__init__`` has built the head; ``functools.wraps`` keeps its signature for the registry."""
        super().__init_subclass__(**kwargs)
        init = cls.__init__

        @functools.wraps(init)
        def __init__(self: "DepthModel", *args: Any, **kw: Any) -> None:
            init(self, *args, **kw)
            if type(self) is cls:
                self._after_init()

        cls.__init__ = __init__  # type: ignore[method-assign]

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
        #: logits → depth (``log_sigmoid``, ``sigmoid`` or ``linear``); set through the registry's ``depth_map``
        self.depth_map: str = DEFAULT_DEPTH_MAP
        #: canonical camera focal length (pixels at the input), None: plain metric output; set by the registry
        self.canonical_focal: float | None = None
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

    def maps_logits(self) -> bool:
        """Whether ``forward`` is this class's (logits → ``depth_map``); experts with their own output say no."""
        return type(self).forward is DepthModel.forward

    def _after_init(self) -> None:
        if self.maps_logits():
            self.init_output()

    def output_conv(self) -> nn.Conv2d | None:
        """The layer that produces the logit: the last registered ``Conv2d`` with one output channel."""
        last = None
        for module in self.modules():
            if isinstance(module, nn.Conv2d) and module.out_channels == 1:
                last = module
        return last

    @torch.no_grad()
    def init_output(self, depth: float | None = None) -> float | None:
        """Set the head's bias so that a zero head input gives ``depth`` metres (default: the range's median
        in the map's own scale, :func:`range_median`); returns the bias, or None when the head has no bias."""
        conv = self.output_conv() if self.maps_logits() else None
        if conv is None or conv.bias is None:
            return None
        if depth is None and self.depth_map != "linear":
            bias = 0.0  # σ(0) = ½: the range's median in the map's scale, exactly
        else:
            depth = range_median(self.min_depth, self.max_depth, self.depth_map) if depth is None else depth
            if not depth > 0:
                raise ValueError(f"{self.model_name}: initial depth must be positive metres, got {depth}")
            bias = depth_to_logit(float(depth), self.min_depth, self.max_depth, self.depth_map)
        conv.bias.fill_(bias)
        return bias

    def set_depth_map(self, kind: str) -> None:
        """Use the logits→depth map ``kind`` and re-initialise the head's bias for it (before training)."""
        self.depth_map = check_depth_map(kind)
        self.init_output()

    @abstractmethod
    def forward_logits(self, x: torch.Tensor) -> torch.Tensor:
        """Map normalised RGB ``[B,3,H,W]`` to depth logits ``[B,1,h,w]``. Subclasses implement this."""

    # --- the public contract -------------------------------------------------------------------------
    def normalize(self, image: torch.Tensor) -> torch.Tensor:
        return (image - self.mean) / self.std

    def logits_to_depth(self, z: torch.Tensor) -> torch.Tensor:
        return logits_to_depth(z, self.min_depth, self.max_depth, self.depth_map)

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

    def forward(self, image: torch.Tensor, focal: float | torch.Tensor | None = None) -> torch.Tensor:
        """Metric depth of ``image``. With ``canonical_focal`` set (:mod:`rtdepth.models.canonical`) the
        network predicts depth in the canonical camera and ``focal`` (fx in pixels of ``image``, one value or
        one per image; None: the canonical camera's) maps it back: ``d = d_c · focal / canonical_focal``."""
        self.check_input(image)
        depth = self.logits_to_depth(self.forward_logits(self.normalize(image)))
        if self.post is not None:
            depth = self.post(depth).clamp(self.min_depth, self.max_depth)
        if self.canonical_focal is not None and focal is not None:
            depth = from_canonical(depth, focal, self.canonical_focal)
        return depth

    @torch.no_grad()
    def predict(self, image: torch.Tensor, resize_input: bool = True, fx: float | None = None, *,
                camera: Camera | None = None, tta: str | None = None) -> torch.Tensor:
        """Depth at the input's resolution: ``[B,3,H,W]`` (or ``[3,H,W]``) in [0,1] → ``[B,1,H,W]`` metres,
        through the predict contract (:func:`rtdepth.models.predict.predict_depth`): the image resized to the
        native ``input_size`` (when ``resize_input``), the camera's focal length handed to a canonical-camera
        model at the network input, the depth resized back. ``camera`` (or just ``fx``, pixels of ``image``);
        none: the assumed camera. Runs in eval mode, restoring the mode after."""
        if fx is not None:
            if camera is not None:
                raise ValueError(f"{self.model_name}.predict: give camera or fx, not both")
            camera = make_camera(fx=fx)
        if isinstance(image, torch.Tensor) and image.ndim == 3:
            image = image[None]
        self.check_rgb(image)  # shape only: the size rule (input_multiple) applies after the resize
        return predict_batch(self, image, camera, tta=tta, resize=resize_input)

    # --- persistence (Hugging Face layout: config.json + model.safetensors) ---------------------------
    def config_json(self) -> dict[str, Any]:
        """What ``config.json`` holds: the registered name, the format version and the constructor options."""
        return {"rtdepth_model": self.model_name, "format_version": FORMAT_VERSION, "config": self.model_config}

    def save_pretrained(self, directory: str | os.PathLike) -> Path:
        """Write ``config.json`` and ``model.safetensors`` into ``directory`` (atomically, file by file)."""
        from safetensors.torch import save_file

        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        with atomic_path(directory / WEIGHTS_NAME) as tmp:
            save_file(state, str(tmp), metadata={"rtdepth_model": self.model_name})
        write_json_atomic(directory / CONFIG_NAME, self.config_json())
        return directory

    def extra_repr(self) -> str:
        return (f"input_size={self.input_size}, output_stride={self.output_stride}, "
                f"depth_range=[{self.min_depth}, {self.max_depth}], depth_map={self.depth_map}, "
                f"refine={list(self.refine)}")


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
    return upgrade_model_config(cfg)


def upgrade_model_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """Bring a ``config.json`` of an older format to this one, behaviour unchanged: a version-1 real-time model
    (no ``depth_map`` recorded) mapped logits with ``sigmoid``, so that is written into its options."""
    version = int(cfg.get("format_version", 1))
    options = cfg.get("config", {})
    if version < 2 and "depth_map" not in options:
        try:
            realtime = "realtime" in model_tags(str(cfg["rtdepth_model"]))
        except KeyError:
            realtime = False  # an unregistered model: load_model names it
        if realtime:
            cfg = {**cfg, "config": {**options, "depth_map": LEGACY_DEPTH_MAP}}
    return cfg
