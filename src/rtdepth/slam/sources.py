"""Depth sources for odometry and mapping: the sensor's depth, a depth model (any runtime), a router.

A source maps ``(rgb uint8 [H,W,3], frame)`` to depth ``[H,W]`` float32 metres (0 = invalid):

- ``sensor`` (or ``gt``): the frame's own depth (sensor or ground truth);
- a model: anything :func:`rtdepth.deploy.load_runtime` opens (model folder, ONNX file, artifact folder) or a
  ``DepthModel``; ``runtime="onnx"`` exports a PyTorch model to ONNX once (cached beside the run) and runs
  it with ONNX Runtime, the fastest CPU runtime measured in docs/BENCHMARKS.md;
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
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float().div_(255.0)
        # the predict contract: a canonical-camera model maps its output to metres with the frames' focal length
        d = predict_depth(self.model, [x], self.camera)[0]
        d = d.float().numpy().reshape(rgb.shape[:2])
        return np.where(np.isfinite(d) & (d > 0), d, 0).astype(np.float32)


BACKENDS = ("auto", "torch", "onnxruntime", "openvino")
#: ONNX Runtime's intra-op threads spin-wait after each run by default; in the SLAM loop the odometry runs
#: right after the depth model on the same cores, and the spinning threads take them from it
#: (benchmarks/slam_speed.py measures both)
NO_SPIN = {"session.intra_op.allow_spinning": "0"}


def load_depth_source(spec: Any, *, runtime: str = "auto", threads: int | None = None,
                      cache_dir: str | os.PathLike | None = None, backend: str | None = None) -> DepthSource:
    """A :class:`DepthSource` from ``"sensor"``/``"gt"``, ``"route:PATH"``, a model path, or an object with
    ``predict``. ``runtime``: ``auto`` (ONNX Runtime for PyTorch model folders, as given otherwise),
    ``torch`` or ``onnx``. ``backend`` (overrides ``runtime``): a deploy backend (``torch``, ``onnxruntime``,
    ``openvino``) or ``auto`` — :func:`rtdepth.deploy.auto.select_runtime`, the fastest installed runtime whose
    depth stays within 1 % of the model's own."""
    if isinstance(spec, DepthSource):
        return spec
    if not isinstance(spec, (str, os.PathLike)):
        return ModelDepth(spec, type(spec).__name__)
    text = os.fspath(spec)
    if text in SENSOR_NAMES:
        return SensorDepth()
    if text.startswith("route:") or text == "route":
        return _router(text.split(":", 1)[1] if ":" in text else "")
    if backend is not None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        from ..deploy.auto import select_runtime

        path = Path(text)
        if not path.exists():
            raise FileNotFoundError(f"{path}: --depth is neither 'sensor' nor a model folder / ONNX file / artifact")
        rt, why = select_runtime(path, backend=backend, threads=threads)
        src = ModelDepth(rt, f"{path.name} ({rt.name} {rt.precision})")
        src.chosen = why
        return src
    if runtime not in ("auto", "torch", "onnx"):
        raise ValueError(f"runtime must be auto, torch or onnx, got {runtime!r}")
    from ..deploy import load_runtime

    path = Path(text)
    if not path.exists():
        raise FileNotFoundError(f"{path}: --depth is neither 'sensor' nor a model folder / ONNX file / artifact")
    if path.is_dir() and (path / "config.json").is_file() and runtime in ("auto", "onnx"):
        onnx_path = _export_once(path, cache_dir)
        return ModelDepth(load_runtime(onnx_path, threads=threads, session_config=NO_SPIN),
                          f"{path.name} (onnxruntime)")
    if path.suffix == ".onnx":
        rt = load_runtime(path, threads=threads, session_config=NO_SPIN)
        return ModelDepth(rt, f"{path.name} ({rt.backend})")
    rt = load_runtime(path, threads=threads)
    return ModelDepth(rt, f"{path.name} ({rt.backend})")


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


def _router(path: str) -> DepthSource:
    try:
        from ..route import load_router  # type: ignore[attr-defined]
    except ImportError as err:
        raise ImportError("--depth route:PATH needs the rtdepth.route package (the expert router), which is not "
                          f"installed in this checkout ({err})") from None
    if not path:
        raise ValueError("--depth route:PATH: name the router folder")
    return ModelDepth(load_router(path), f"router {Path(path).name}")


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
