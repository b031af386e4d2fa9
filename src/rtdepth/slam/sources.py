"""Depth sources for odometry and mapping: the sensor's depth, a depth model (any runtime), a router.

A source maps ``(rgb uint8 [H,W,3], frame)`` to depth ``[H,W]`` float32 metres (0 = invalid):

- ``sensor`` (or ``gt``): the frame's own depth (sensor or ground truth);
- a model: anything :func:`rtdepth.deploy.load_runtime` opens (model folder, ONNX file, artifact folder, a
  shipped model's name) or a ``DepthModel``, on the deploy runtime ``backend`` names (``auto``: the fastest
  within 1 % of the model, as ``rtdepth predict --backend auto``);
- ``route:PATH``: a router from ``rtdepth.route`` (``load_router``), which honours the model contract.

Models predict at their native size; the prediction is resized to the frame with
:func:`rtdepth.models.resize_depth` (the predict contract, :func:`rtdepth.models.predict_depth`).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from abc import ABC, abstractmethod
from typing import Any, Callable

import numpy as np
import torch

from ..data.camera import Camera, camera_from_K
from ..data.sample import image_tensor
from ..models.predict import predict_depth

SENSOR_NAMES = ("sensor", "gt")


class DepthSource(ABC):
    """``source(rgb, frame) -> depth``; ``name`` says what it is; ``needs_sensor`` when it reads the frame's
    depth."""

    name = "depth"
    needs_sensor = False
    #: the frames' camera (set by :meth:`bind_camera`; None: the assumed camera of the predict contract)
    camera: Camera | None = None

    def bind_camera(self, K: np.ndarray) -> None:
        """Record the frames' intrinsics (canonical-camera models need the focal length to return metres)."""
        self.camera = camera_from_K(K)

    @property
    def fx(self) -> float | None:
        """The frames' focal length in pixels (None before :meth:`bind_camera`)."""
        return None if self.camera is None else self.camera.fx

    @abstractmethod
    def __call__(self, rgb: np.ndarray, frame: Any) -> np.ndarray:
        """Metric depth ``[H,W]`` float32 (0 = invalid) for ``rgb`` of ``frame``."""


class SensorDepth(DepthSource):
    name = "sensor"
    needs_sensor = True

    def __call__(self, rgb: np.ndarray, frame: Any) -> np.ndarray:
        if frame.depth is None:
            raise ValueError(f"{frame.name}: the input has no depth; pass a model with --depth")
        return frame.depth


class ModelDepth(DepthSource):
    """A depth model, runtime or router, run through the predict contract (:func:`rtdepth.models.predict_depth`)."""

    #: what ``backend="auto"`` chose and why (``select_runtime``'s sentence), else ``None``
    chosen: str | None = None

    def __init__(self, model: Any, name: str) -> None:
        if getattr(model, "input_size", None) is None or not callable(model):
            raise TypeError(f"{name}: a depth source needs a depth model (input_size and a call, the predict "
                            f"contract), got {type(model).__name__}")
        self.model = model
        self.name = name

    @torch.inference_mode()
    def __call__(self, rgb: np.ndarray, frame: Any) -> np.ndarray:
        x = image_tensor(rgb)
        # the predict contract: a canonical-camera model maps its output to metres with the frames' focal length
        d = predict_depth(self.model, [x], self.camera)[0]
        d = d.float().numpy().reshape(rgb.shape[:2])
        return np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)


BACKENDS = ("auto", "torch", "onnxruntime", "openvino")
#: the former ``runtime`` option's words, as deploy backends (its ``auto`` was ONNX Runtime)
RUNTIME_ALIASES = {"auto": "onnxruntime", "onnx": "onnxruntime", "torch": "torch"}


def load_depth_source(spec: Any, *, backend: str = "auto", threads: int | None = None,
                      cache_dir: str | os.PathLike | None = None, runtime: str | None = None) -> DepthSource:
    """A :class:`DepthSource` from ``"sensor"``/``"gt"``, ``"route:PATH"``, a model path or shipped name, or a
    model object. ``backend`` — the same word and meaning as ``rtdepth predict --backend``: a deploy backend
    (``torch``, ``onnxruntime``, ``openvino``) or ``auto`` (:func:`rtdepth.deploy.auto.select_runtime`, the fastest
    installed runtime whose depth stays within 1 % of the model's own); ONNX Runtime never spin-waits here
    (``deploy.backends.onnxruntime.NO_SPIN``). ``onnxruntime`` on a PyTorch model folder exports it to ONNX once (cached in
    ``cache_dir``). ``runtime``: the former option (``auto``/``onnx`` → ``onnxruntime``, ``torch``)."""
    if runtime is not None:
        if runtime not in RUNTIME_ALIASES:
            raise ValueError(f"runtime must be auto, torch or onnx, got {runtime!r}")
        backend = RUNTIME_ALIASES[runtime]
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if isinstance(spec, DepthSource):
        return spec
    if not isinstance(spec, (str, os.PathLike)):
        return ModelDepth(spec, type(spec).__name__)
    text = os.fspath(spec)
    if text in SENSOR_NAMES:
        return SensorDepth()
    if text.startswith("route:") or text == "route":
        return _router(text.split(":", 1)[1] if ":" in text else "", backend, threads)
    from ..deploy import load_runtime
    from ..deploy.auto import select_runtime
    from ..deploy.backends.onnxruntime import NO_SPIN
    from ..models.assets import resolve_model_path

    try:
        path = resolve_model_path(text, "depth model")
    except FileNotFoundError as err:
        raise FileNotFoundError(f"--depth is neither 'sensor' nor a model: {err}") from None
    if backend == "onnxruntime" and path.is_dir() and (path / "config.json").is_file():
        rt = load_runtime(_export_once(path, cache_dir), threads=threads, session_config=NO_SPIN)
        why = f"runtime {rt.name} ({rt.precision}), exported once to ONNX"
    else:
        rt, why = select_runtime(path, backend=backend, threads=threads, session_config=NO_SPIN)
    src = ModelDepth(rt, f"{path.name} ({rt.name} {rt.precision})")
    src.chosen = why
    return src


def _export_once(model_dir: Path, cache_dir: str | os.PathLike | None) -> Path:
    """Export a PyTorch model folder to ONNX (verified against PyTorch) once; re-use it when it exists."""
    from ..deploy.export import export_onnx
    from ..models import load_model

    cache = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / "rtdepth-slam-onnx"
    cache.mkdir(parents=True, exist_ok=True)
    weights = model_dir / "model.safetensors"
    stamp = int(weights.stat().st_mtime) if weights.is_file() else 0
    out = cache / f"{model_dir.name}-{stamp}.onnx"
    if not out.is_file():
        export_onnx(load_model(model_dir), out, num_samples=2)
    return out


def _router(path: str, backend: str | None = None, threads: int | None = None) -> DepthSource:
    from ..route import load_router

    if not path:
        raise ValueError("--depth route:PATH: name the router folder")
    return ModelDepth(load_router(path, backend=backend, threads=threads), f"router {Path(path).name}")


class Restorer:
    """``--restore``: assess each frame with ``rtdepth.perception.assess`` and restore it with ``restore``
    (a clean frame passes through). Imported lazily: the perception layer is optional here."""

    def __init__(self, method: str = "auto") -> None:
        try:
            from ..perception import assess, restore  # type: ignore[attr-defined]
        except ImportError as err:
            raise ImportError("--restore needs the rtdepth.perception package (assess/restore), which is not "
                              f"installed in this checkout ({err})") from None
        self._assess: Callable = assess
        self._restore: Callable = restore
        self.method = method

    def __call__(self, rgb: np.ndarray) -> tuple[np.ndarray, str]:
        """``(restored uint8 frame, label)``; the label is the assessed degradation and its severity
        (``clean`` frames pass through unchanged)."""
        report = self._assess(rgb)
        out = np.asarray(self._restore(rgb, report, method=self.method))
        primary = getattr(report, "primary", "?")
        label = primary if primary == "clean" else f"{primary}:{getattr(report, 'severity', '?')}"
        return out.astype(np.uint8, copy=False), label
