"""One runtime interface for a PyTorch model folder, an ONNX file or an artifact folder.

``load_runtime(path)`` returns a :class:`Runtime` with

* ``forward(image)`` — ``[B,3,H,W]`` RGB in [0, 1] **at the native size** → depth ``[B,1,h,w]`` (float32, CPU
  unless the PyTorch runtime runs on CUDA); also ``runtime(image)``, so :func:`rtdepth.engine.load_any` and
  ``infer_images`` accept it;
* ``predict(image)`` — the :meth:`DepthModel.predict` contract: ``[B,3,H,W]`` or ``[3,H,W]`` at any size, the
  image resized bilinearly to the native size, the depth resized back with :func:`rtdepth.models.resize_depth`;
* ``input_size`` (H, W), ``backend`` (``"torch"`` | ``"onnxruntime"``), ``mode`` (PyTorch) or ``provider``
  (ONNX Runtime), ``threads``, ``precision`` (``fp32``/``fp16``/``int8`` of the artifact), ``min_depth``,
  ``max_depth``, ``output_kind``, ``info`` (:class:`~rtdepth.deploy.artifact.ArtifactInfo`).

PyTorch modes (CPU):

==================  ==================================================================================
``eager``           the module as is, under ``torch.inference_mode``
``channels_last``   eager with weights and input in channels-last memory format (oneDNN's preferred layout)
``jit``             ``torch.jit.trace`` → ``torch.jit.freeze`` (folds BatchNorm into convolutions,
                    constants inlined), channels-last (``optimize_for_inference`` is left out: its MKL-DNN
                    layout conversions made SPEED 1.4× slower)
``compile``         ``torch.compile`` with Inductor freezing, channels-last (needs a C++ compiler; compiles
                    at load — a minute or more)
``bf16``            eager, channels-last, under ``torch.autocast("cpu", torch.bfloat16)`` (AMX/AVX-512 bf16)
``jit_bf16``        ``jit`` traced under bf16 autocast (bf16 weights frozen into the graph)
==================  ==================================================================================

``precision`` names the artifact's stored precision; a PyTorch fp16 folder is upcast to fp32 on load (CPU has
no fast fp16 convolutions); ``bf16``/``jit_bf16`` compute in bfloat16 whatever the weights. A
:class:`TorchRuntime` takes over the module it is given (``eval()``, fp32, moved to the device and, for the
channels-last modes, to that memory format — in place, as ``nn.Module.to`` does).

Threads: ``threads`` sets ONNX Runtime's intra-op pool of this session; for PyTorch it calls
``torch.set_num_threads``, which is **process-global** (the benchmark therefore runs each thread count in
its own subprocess). ``threads=None`` keeps ``torch.get_num_threads()`` (both backends use that number).
"""

from __future__ import annotations

import os
import warnings
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ..models import load_model, resize_depth
from ..models.canonical import from_canonical, input_focal
from .artifact import ArtifactInfo, read_artifact

TORCH_MODES = ("eager", "channels_last", "jit", "compile", "bf16", "jit_bf16")
PROVIDER_ALIASES = {
    "cpu": "CPUExecutionProvider",
    "cuda": "CUDAExecutionProvider",
    "tensorrt": "TensorrtExecutionProvider",
    "trt": "TensorrtExecutionProvider",
    "openvino": "OpenVINOExecutionProvider",
    "dnnl": "DnnlExecutionProvider",
}


class RuntimeConfigError(ValueError):
    """An option of :func:`load_runtime` cannot be honoured here (unknown mode, unavailable provider…)."""


def available_providers() -> list[str]:
    """ONNX Runtime's execution providers usable in this installation (``[]`` without onnxruntime)."""
    try:
        import onnxruntime as ort
    except ImportError:
        return []
    return list(ort.get_available_providers())


def resolve_provider(provider: str | None) -> str:
    """``None``/``"cpu"`` → ``CPUExecutionProvider``; ``"cuda"``, ``"tensorrt"``… → the full name; an
    unavailable provider raises :class:`RuntimeConfigError` listing the available ones."""
    name = "CPUExecutionProvider" if provider is None else PROVIDER_ALIASES.get(provider.lower(), provider)
    avail = available_providers()
    if name not in avail:
        raise RuntimeConfigError(f"execution provider {provider!r} ({name}) is not available in this onnxruntime "
                                 f"installation; available: {avail or 'none (onnxruntime not installed)'}")
    return name


class Runtime(ABC):
    """The common interface (see the module docstring)."""

    backend: str
    input_size: tuple[int, int]
    threads: int
    precision: str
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
    def predict(self, image: torch.Tensor, resize_input: bool = True, fx: float | None = None) -> torch.Tensor:
        """Depth at the input's resolution: ``[B,3,H,W]``/``[3,H,W]`` in [0, 1] → ``[B,1,H,W]`` (float32, CPU).
        ``fx``: the focal length in pixels of ``image`` (used by canonical-camera models)."""
        if isinstance(image, torch.Tensor) and image.ndim == 3:
            image = image[None]
        image = self._check(image, native=False)
        H, W = image.shape[-2:]
        x = image.float()
        if resize_input and (H, W) != self.input_size:
            x = F.interpolate(x, size=self.input_size, mode="bilinear", align_corners=False)
        elif not resize_input and (H, W) != self.input_size:
            raise ValueError(f"{self.name}: resize_input=False needs the native size {self.input_size}, got {(H, W)}")
        focal = None if fx is None or self.canonical_focal is None else input_focal(fx, int(W), int(x.shape[-1]))
        depth = (self(x) if focal is None else self(x, focal)).float().cpu()
        return resize_depth(depth, (int(H), int(W)))

    def files(self) -> list[Path]:
        """Files loaded from disk (empty for an in-memory model)."""
        return self.info.files() if self.info is not None else []

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.name}, input_size={self.input_size}, threads={self.threads}, "
                f"precision={self.precision})")


# --- PyTorch -----------------------------------------------------------------------------------------------
class TorchRuntime(Runtime):
    """A ``DepthModel`` run by PyTorch in one of :data:`TORCH_MODES` (``input_size`` overrides the model's
    native size: the size it is traced at and ``forward`` expects)."""

    backend = "torch"

    def __init__(self, model: nn.Module, *, mode: str = "eager", threads: int | None = None,
                 device: str = "cpu", info: ArtifactInfo | None = None,
                 input_size: tuple[int, int] | None = None) -> None:
        if mode not in TORCH_MODES:
            raise RuntimeConfigError(f"unknown PyTorch mode {mode!r}; choose one of {list(TORCH_MODES)}")
        if not hasattr(model, "input_size"):
            raise TypeError(f"{type(model).__name__}: a runtime needs a DepthModel (with input_size)")
        if threads is not None:
            if threads < 1:
                raise RuntimeConfigError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(int(threads))
        self.threads = torch.get_num_threads()
        self.mode = mode
        self.device = torch.device(device)
        self.info = info
        self.model = model.float().eval().to(self.device)
        self.canonical_focal = getattr(model, "canonical_focal", None)
        size = model.input_size if input_size is None else input_size
        if len(size) != 2 or min(size) <= 0:
            raise RuntimeConfigError(f"input_size must be (H, W) with positive sides, got {size}")
        self.input_size = (int(size[0]), int(size[1]))
        self.min_depth = float(model.min_depth)
        self.max_depth = float(model.max_depth)
        self.output_kind = getattr(model, "output_kind", "metric")
        self.precision = info.precision if info is not None else "fp32"
        self.channels_last = mode in ("channels_last", "jit", "compile", "bf16", "jit_bf16")
        self.autocast = mode in ("bf16", "jit_bf16")
        self._fn = self._build()

    @property
    def name(self) -> str:
        return f"torch/{self.mode}"

    def _autocast(self):
        if self.autocast:
            return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)
        return torch.autocast(device_type=self.device.type, enabled=False)

    def _build(self):
        model = self.model
        if self.channels_last:
            model = model.to(memory_format=torch.channels_last)
        if self.mode in ("eager", "channels_last", "bf16"):
            return model
        example = self._example()
        if self.mode == "compile":
            try:
                import torch._inductor.config as inductor_config

                fn = torch.compile(model)
                # freezing: weights become constants, so Inductor folds BatchNorm and prepacks oneDNN weights
                with inductor_config.patch(freezing=True), torch.inference_mode():
                    fn(example)  # compiles now, so that a broken toolchain fails here, not mid-benchmark
            except Exception as err:  # inductor raises many error types (missing compiler, unsupported op)
                raise RuntimeConfigError(f"torch.compile does not work here: {type(err).__name__}: {err}") from err
            return fn
        # jit / jit_bf16: trace, freeze (BatchNorm folded, weights inlined), optimise for inference
        with torch.no_grad(), self._autocast(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            warnings.simplefilter("ignore", DeprecationWarning)  # TorchScript is deprecated in favour of export
            traced = torch.jit.trace(model, example, check_trace=False)
            # freeze folds BatchNorm into the convolutions and inlines the weights. Not optimize_for_inference:
            # it converts to MKL-DNN tensors around every convolution, which measured 1.4x slower on SPEED
            # (CPU time 28.5 vs 19.9 ms per call, 1 thread; benchmarks/deploy_tables.py)
            frozen = torch.jit.freeze(traced.eval())
            frozen(example)  # the first calls run the profiling executor's optimisation passes
            frozen(example)
        return frozen

    def _example(self) -> torch.Tensor:
        x = torch.rand(1, 3, *self.input_size, device=self.device)
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        image = self._check(image, native=True)
        x = image.to(device=self.device, dtype=torch.float32)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), self._autocast():
            if self.mode in ("jit", "jit_bf16") and x.shape[0] != 1:
                out = torch.cat([self._fn(x[i:i + 1]) for i in range(x.shape[0])])  # traced at batch 1
            else:
                out = self._fn(x)
        return out.float().contiguous()


# --- ONNX Runtime ------------------------------------------------------------------------------------------
class OnnxRuntime(Runtime):
    """An ONNX file run by an ONNX Runtime ``InferenceSession`` (all graph optimisations on)."""

    backend = "onnxruntime"

    def __init__(self, path: str | os.PathLike, *, threads: int | None = None, provider: str | None = None,
                 info: ArtifactInfo | None = None, optimization: str = "all",
                 session_config: dict[str, str] | None = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError as err:  # pragma: no cover - onnxruntime is in the [onnx] extra
            raise ImportError("running an ONNX artifact needs onnxruntime (pip install rtdepth[onnx])") from err
        path = Path(path)
        self.info = info if info is not None else read_artifact(path)
        self.provider = resolve_provider(provider)
        levels = {"all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
                  "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
                  "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
                  "none": ort.GraphOptimizationLevel.ORT_DISABLE_ALL}
        if optimization not in levels:
            raise RuntimeConfigError(f"optimization must be one of {list(levels)}, got {optimization!r}")
        if threads is not None and threads < 1:
            raise RuntimeConfigError(f"threads must be >= 1, got {threads}")
        self.threads = int(threads) if threads is not None else torch.get_num_threads()
        so = ort.SessionOptions()
        so.graph_optimization_level = levels[optimization]
        so.intra_op_num_threads = self.threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3
        for key, value in (session_config or {}).items():  # e.g. {"session.intra_op.allow_spinning": "0"}
            so.add_session_config_entry(str(key), str(value))
        providers = [self.provider] if self.provider == "CPUExecutionProvider" else [self.provider,
                                                                                     "CPUExecutionProvider"]
        try:
            self.session = ort.InferenceSession(str(path), so, providers=providers)
        except Exception as err:  # onnxruntime raises its own exception types
            raise ValueError(f"{path}: ONNX Runtime cannot load this model ({err})") from err
        self.metadata: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1:
            raise ValueError(f"{path}: expected one input (image [B,3,H,W]), the graph has {[i.name for i in inputs]}")
        shape = inputs[0].shape
        if len(shape) != 4 or shape[1] != 3 or not all(isinstance(s, int) for s in shape[2:]):
            raise ValueError(f"{path}: input {inputs[0].name!r} must be [B,3,H,W] with a static H, W; got {shape}")
        self.input_name = inputs[0].name
        self.output_name = outputs[0].name
        self.input_dtype = np.float16 if inputs[0].type == "tensor(float16)" else np.float32
        self.batch = shape[0] if isinstance(shape[0], int) else None  # None: dynamic batch
        self.input_size = (int(shape[2]), int(shape[3]))
        if self.info.input_size is not None and tuple(self.info.input_size) != self.input_size:
            meta = self.info.meta_path or path
            raise ValueError(f"{meta}: input_size {list(self.info.input_size)} disagrees with the graph's input "
                             f"{list(self.input_size)}")
        self.min_depth = self.info.min_depth
        self.max_depth = self.info.max_depth
        focal = self.metadata.get("rtdepth.canonical_focal")
        self.canonical_focal = None if focal is None else float(focal)
        self.output_kind = self.info.output_kind
        self.precision = self.info.precision
        self.path = path

    @property
    def name(self) -> str:
        return f"onnxruntime/{self.provider}"

    def _run(self, x: np.ndarray) -> np.ndarray:
        return self.session.run([self.output_name], {self.input_name: x})[0]

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        image = self._check(image, native=True)
        x = image.detach().to("cpu", torch.float32).contiguous().numpy().astype(self.input_dtype, copy=False)
        step = self.batch or x.shape[0]
        if x.shape[0] % step:
            raise ValueError(f"{self.path}: the graph has a static batch of {step}; got a batch of {x.shape[0]}")
        outs = [self._run(x[i:i + step]) for i in range(0, x.shape[0], step)]
        out = np.concatenate(outs) if len(outs) > 1 else outs[0]
        return torch.from_numpy(np.ascontiguousarray(out, dtype=np.float32))


# --- the loader --------------------------------------------------------------------------------------------
def load_runtime(path_or_model: Any, threads: int | None = None, provider: str | None = None,
                 mode: str = "eager", **options: Any) -> Runtime:
    """Open a PyTorch model folder, an ONNX file (with or without sidecar), an artifact folder, or an
    in-memory ``DepthModel`` as a :class:`Runtime`.

    ``provider`` (ONNX Runtime): ``None``/``"cpu"``, ``"cuda"``, ``"tensorrt"`` or a full provider name; for
    PyTorch only ``None``/``"cpu"``/``"cuda"`` (the device). ``mode`` (PyTorch): one of :data:`TORCH_MODES`.
    ``options`` (ONNX Runtime): ``optimization`` (graph level: all/extended/basic/none) and ``session_config``
    (``SessionOptions`` config entries, e.g. ``{"session.intra_op.allow_spinning": "0"}`` so that idle pool
    threads sleep instead of spinning — kinder to other processes on a shared CPU).
    """
    if isinstance(path_or_model, Runtime):
        return path_or_model
    if mode not in TORCH_MODES:
        raise RuntimeConfigError(f"unknown PyTorch mode {mode!r}; choose one of {list(TORCH_MODES)}")
    if isinstance(path_or_model, nn.Module):
        return TorchRuntime(path_or_model, mode=mode, threads=threads, device=_torch_device(provider))
    info = read_artifact(path_or_model)
    if info.format == "onnx":
        if mode != "eager":
            raise RuntimeConfigError(f"{info.path}: mode {mode!r} applies to PyTorch models; this is an ONNX "
                                     f"artifact (use provider= and threads=)")
        return OnnxRuntime(info.file, threads=threads, provider=provider, info=info, **options)
    if options:
        raise RuntimeConfigError(f"options {sorted(options)} apply to ONNX Runtime, not to a PyTorch model")
    device = _torch_device(provider)
    model = load_torch_model(info.file, map_location=device)
    if info.input_size is None:
        info.input_size = tuple(model.input_size)  # type: ignore[assignment]
        info.min_depth, info.max_depth = float(model.min_depth), float(model.max_depth)
        info.output_kind = getattr(model, "output_kind", "metric")
    return TorchRuntime(model, mode=mode, threads=threads, device=device, info=info)


def load_torch_model(directory: str | os.PathLike, map_location: str = "cpu") -> nn.Module:
    """A PyTorch model folder: ``load_model``, or the compression layer's ``load_pruned_model`` when its
    ``config.json`` carries a channel plan (a structurally pruned model no longer fits its registry config)."""
    from ..models.base import read_model_config

    cfg = read_model_config(directory)
    if "channel_plan" in cfg:
        from .prune import load_pruned_model

        return load_pruned_model(directory, map_location=map_location)
    return load_model(directory, map_location=map_location)


def _torch_device(provider: str | None) -> str:
    if provider is None or provider.lower() in ("cpu", "cpuexecutionprovider"):
        return "cpu"
    if provider.lower() in ("cuda", "cudaexecutionprovider"):
        if not torch.cuda.is_available():
            raise RuntimeConfigError(f"provider {provider!r}: CUDA is not available to this PyTorch "
                                     f"({torch.__version__})")
        return "cuda"
    raise RuntimeConfigError(f"provider {provider!r} does not apply to a PyTorch model (use 'cpu' or 'cuda'; "
                             f"execution providers such as TensorRT need an ONNX artifact)")
