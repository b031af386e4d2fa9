"""One runtime interface for every backend: a PyTorch model folder, an ONNX file, an OpenVINO IR or an artifact
folder, run by PyTorch, ONNX Runtime or OpenVINO.

``load_runtime(path, backend=..., precision=...)`` resolves the path **once** into an
:class:`~rtdepth.deploy.artifact.ArtifactInfo` (:func:`~rtdepth.deploy.artifact.read_artifact`) and hands it to
a backend of :mod:`rtdepth.deploy.backends` (``torch``, ``onnxruntime``, ``openvino``), which builds the
:class:`Runtime`. Every runtime has

* ``forward(image)`` — ``[B,3,H,W]`` RGB in [0, 1] **at the native size** → depth ``[B,1,h,w]`` (float32, CPU);
  also ``runtime(image)``, so :func:`rtdepth.engine.load_any` and ``infer_images`` accept it;
* ``predict(image, camera=None)`` — the predict contract (:func:`rtdepth.models.predict.predict_depth`):
  ``[B,3,H,W]`` or ``[3,H,W]`` at any size, the image resized bilinearly to the native size, the camera's focal
  length handed to a canonical-camera graph, the depth resized back with :func:`rtdepth.models.resize_depth`;
* ``input_size`` (H, W), ``backend``, ``name`` (``torch/jit``, ``onnxruntime/CPUExecutionProvider``,
  ``openvino/CPU``), ``threads``, ``precision`` (what it computes in: ``fp32``/``fp16``/``bf16``/``int8``; a
  requested precision the hardware lacks is reported as what actually runs), ``device``, ``min_depth``,
  ``max_depth``, ``output_kind``, ``info`` (the :class:`~rtdepth.deploy.artifact.ArtifactInfo`).

Which backend runs which artifact, and in which precision, is in :mod:`rtdepth.deploy.backends`; PyTorch
modes (``eager``, ``channels_last``, ``jit``, ``compile``, ``bf16``, ``jit_bf16``) in
:mod:`rtdepth.deploy.backends.pytorch`.

Threads: ``threads`` sets the intra-op pool of an ONNX Runtime session or an OpenVINO compiled model; for
PyTorch it calls ``torch.set_num_threads``, which is **process-global** (the benchmark therefore runs each
thread count in its own subprocess). ``threads=None`` keeps ``torch.get_num_threads()``.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ..data.camera import Camera, make_camera
from ..models import load_model
from ..models.canonical import from_canonical
from ..models.predict import predict_batch
from .artifact import ArtifactInfo, read_artifact
from .errors import RuntimeConfigError

# names that moved into the backend modules, still importable from here
_MOVED = {"TorchRuntime": "pytorch", "TORCH_MODES": "pytorch", "OnnxRuntime": "onnxruntime",
          "available_providers": "onnxruntime", "resolve_provider": "onnxruntime", "PROVIDER_ALIASES": "onnxruntime",
          "OpenVinoRuntime": "openvino"}


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(f"{__package__}.backends.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class Runtime(ABC):
    """The common interface (see the module docstring)."""

    backend: str
    input_size: tuple[int, int]
    threads: int
    precision: str
    device: str = "cpu"
    min_depth: float | None
    max_depth: float | None
    output_kind: str
    info: ArtifactInfo | None

    @abstractmethod
    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """``[B,3,H,W]`` at the native ``input_size`` → depth ``[B,1,h,w]`` float32."""

    @property
    @abstractmethod
    def name(self) -> str:
        """``backend/mode`` or ``backend/provider``, e.g. ``torch/jit``, ``onnxruntime/CPUExecutionProvider``."""

    #: canonical-camera focal length (pixels at the input) of the model: its graph outputs canonical depth
    canonical_focal: float | None = None

    def __call__(self, image: torch.Tensor, focal: Any = None) -> torch.Tensor:
        """``forward``, then (for a canonical-camera model given ``focal``, fx in pixels at the native size)
        the map back to metres ``d = d_c · focal / canonical_focal`` (:mod:`rtdepth.models.canonical`)."""
        depth = self.forward(image)
        if self.canonical_focal is not None and focal is not None:
            depth = from_canonical(depth, focal, self.canonical_focal)
        return depth

    @property
    def model_name(self) -> str:
        """The registry name of the model this runtime runs (from the model or the artifact's metadata)."""
        model = getattr(self, "model", None)
        if model is not None and hasattr(model, "model_name"):
            return str(model.model_name)
        name = getattr(self, "metadata", {}).get("rtdepth.model_name")
        if name:
            return str(name)
        if self.info is not None:
            name = self.info.extra.get("model_name")
            if name:
                return str(name)
            return self.info.file.stem
        return type(self).__name__

    def _check(self, image: Any, native: bool) -> torch.Tensor:
        if not isinstance(image, torch.Tensor):
            raise TypeError(f"{self.name}: image must be a torch.Tensor, got {type(image).__name__}")
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"{self.name}: image must be [B,3,H,W] RGB, got shape {tuple(image.shape)}")
        if native and tuple(image.shape[-2:]) != self.input_size:
            raise ValueError(f"{self.name}: forward takes the native size {self.input_size[1]}x{self.input_size[0]}"
                             f" (H, W = {self.input_size}), got {tuple(image.shape[-2:])}; use predict() to resize")
        return image

    @torch.no_grad()
    def predict(self, image: torch.Tensor, resize_input: bool = True, fx: float | None = None, *,
                camera: Camera | None = None, tta: str | None = None) -> torch.Tensor:
        """Depth at the input's resolution: ``[B,3,H,W]``/``[3,H,W]`` in [0, 1] → ``[B,1,H,W]`` (float32, CPU),
        through the predict contract (:func:`rtdepth.models.predict.predict_depth`). ``camera`` (or ``fx``, the
        focal length in pixels of ``image``): used by canonical-camera models; none: the assumed camera."""
        if isinstance(image, torch.Tensor) and image.ndim == 3:
            image = image[None]
        image = self._check(image, native=False)
        if not resize_input and tuple(image.shape[-2:]) != self.input_size:
            raise ValueError(f"{self.name}: resize_input=False needs the native size {self.input_size}, got "
                             f"{tuple(image.shape[-2:])}")
        if fx is not None:
            if camera is not None:
                raise ValueError(f"{self.name}.predict: give camera or fx, not both")
            camera = make_camera(fx=fx)
        return predict_batch(self, image.float().cpu(), camera, tta=tta)

    def files(self) -> list[Path]:
        """Files loaded from disk (empty for an in-memory model)."""
        return self.info.files() if self.info is not None else []

    def graph_stats(self) -> dict[str, Any]:
        """``{"params", "params_source", "macs", "macs_source"}`` of what this runtime runs (``None`` where the
        backend cannot count them); the benchmark reports these."""
        return {"params": None, "params_source": None, "macs": None, "macs_source": None}

    def close(self) -> None:
        """Release what the runtime holds beyond itself (a temporary export); idempotent."""
        tmp = getattr(self, "_tmpdir", None)
        if tmp is not None:
            tmp.cleanup()
            self._tmpdir = None

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.name}, input_size={self.input_size}, threads={self.threads}, "
                f"precision={self.precision})")


# --- PyTorch -----------------------------------------------------------------------------------------------


# --- the loader --------------------------------------------------------------------------------------------
def load_runtime(path_or_model: Any, threads: int | None = None, provider: str | None = None,
                 mode: str = "eager", *, backend: str | None = None, precision: str | None = None,
                 **options: Any) -> Runtime:
    """Open a PyTorch model folder, an ONNX file (with or without sidecar), an OpenVINO IR, an artifact folder,
    an :class:`~rtdepth.deploy.artifact.ArtifactInfo` or an in-memory ``DepthModel`` as a :class:`Runtime`.

    ``backend``: ``"torch"``, ``"onnxruntime"``, ``"openvino"`` (:func:`rtdepth.deploy.backends.list_backends`)
    or ``None`` for the artifact's own (a PyTorch folder → torch, ONNX → onnxruntime, IR → openvino); a backend
    that needs another format converts on load (a PyTorch folder is exported to ONNX, verified, for ONNX
    Runtime and OpenVINO). ``precision``: ``fp32``/``fp16``/``bf16``/``int8`` or ``None`` for the artifact's
    (a backend refuses what it cannot run, naming what it can). ``provider``: the device — ``cpu``/``cuda`` for
    PyTorch, an ONNX Runtime execution provider (``cpu``, ``cuda``, ``tensorrt`` or its full name), an
    OpenVINO device (``CPU``, ``GPU``). ``mode``: the PyTorch mode. ``options``: backend options (ONNX Runtime
    ``optimization``/``session_config``; OpenVINO ``hint``/``config``).
    """
    from .backends import default_backend, get_backend

    if isinstance(path_or_model, Runtime):
        return path_or_model
    if isinstance(path_or_model, nn.Module):
        source: Any = path_or_model
        fmt = "torch"
    elif isinstance(path_or_model, ArtifactInfo):  # already resolved: never read twice
        source, fmt = path_or_model, path_or_model.format
    else:
        source = read_artifact(path_or_model)
        fmt = source.format
    name = backend or default_backend(fmt)
    return get_backend(name).build(source, threads=threads, device=provider, precision=precision, mode=mode,
                                   **options)


def load_torch_model(directory: str | os.PathLike, map_location: str = "cpu") -> nn.Module:
    """A PyTorch model folder: ``load_model``, or the compression layer's ``load_pruned_model`` when its
    ``config.json`` carries a channel plan (a structurally pruned model no longer fits its registry config)."""
    from ..models.base import read_model_config

    cfg = read_model_config(directory)
    if "channel_plan" in cfg:
        from .prune import load_pruned_model

        return load_pruned_model(directory, map_location=map_location)
    return load_model(directory, map_location=map_location)
