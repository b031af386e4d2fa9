"""The ``onnxruntime`` backend: an ONNX file run by an ONNX Runtime ``InferenceSession``.

Providers (``device``): ``cpu`` (``CPUExecutionProvider``, all graph optimisations, NCHWc layouts), ``cuda``
(``CUDAExecutionProvider``), ``tensorrt``/``trt`` (``TensorrtExecutionProvider``; ``precision="fp16"`` builds an
fp16 engine from the fp32 graph) or any full provider name; a provider this installation lacks is refused,
listing those it has (``onnxruntime`` is CPU-only; ``onnxruntime-gpu`` brings CUDA and TensorRT). A GPU provider
falls back to the CPU provider for the nodes it does not take. Precision: the graph's own (fp32, fp16 or INT8 QDQ
as written by ``rtdepth compress``). A PyTorch folder is exported to ONNX (verified) on load.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..artifact import ArtifactInfo, read_artifact
from ..runtime import Runtime, RuntimeConfigError

NAME = "onnxruntime"
FORMATS = ("onnx",)
PRECISIONS = ("fp32", "fp16", "int8")
CUDA, TRT = "CUDAExecutionProvider", "TensorrtExecutionProvider"
PROVIDER_ALIASES = {
    "cpu": "CPUExecutionProvider",
    "cuda": CUDA,
    "gpu": CUDA,
    "tensorrt": TRT,
    "trt": TRT,
    "openvino": "OpenVINOExecutionProvider",
    "dnnl": "DnnlExecutionProvider",
}

#: session options that stop ONNX Runtime's intra-op threads from spin-waiting after each run: in a loop where
#: other work (odometry, the next frame's assessment) runs right after the depth model on the same cores, the
#: spinning threads take the cores from it (benchmarks/slam_speed.py measures both)
NO_SPIN = {"session.intra_op.allow_spinning": "0"}


def is_available() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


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
        hint = " (install onnxruntime-gpu on a machine with CUDA)" if name in (CUDA, TRT) else ""
        raise RuntimeConfigError(f"execution provider {provider!r} ({name}) is not available in this onnxruntime "
                                 f"installation; available: {avail or 'none (onnxruntime not installed)'}{hint}")
    return name


def build(source: Any, *, threads: int | None = None, device: str | None = None, precision: str | None = None,
          mode: str = "eager", **options: Any) -> "OnnxRuntime":
    """An :class:`OnnxRuntime` of an ONNX artifact, or of a PyTorch folder / ``DepthModel`` exported first."""
    from .convert import keep_export_alive, onnx_source

    if mode != "eager":
        where = getattr(source, "path", type(source).__name__)
        raise RuntimeConfigError(f"{where}: mode {mode!r} applies to PyTorch; ONNX Runtime takes device "
                                 f"(provider), threads and precision")
    path, tmp, _ = onnx_source(source, "onnxruntime")
    info = source if tmp is None else read_artifact(path)
    return keep_export_alive(lambda: OnnxRuntime(path, threads=threads, provider=device, info=info,
                                                 precision=precision, **options), tmp)


class OnnxRuntime(Runtime):
    """An ONNX file run by an ONNX Runtime ``InferenceSession`` (all graph optimisations on)."""

    backend = "onnxruntime"

    def __init__(self, path: str | os.PathLike, *, threads: int | None = None, provider: str | None = None,
                 info: ArtifactInfo | None = None, optimization: str = "all",
                 session_config: dict[str, str] | None = None, precision: str | None = None) -> None:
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
        stored = self.info.precision
        if precision not in (None, stored) and not (precision == "fp16" and self.provider == TRT):
            raise RuntimeConfigError(
                f"{path}: ONNX Runtime runs this {stored} graph as stored, not at precision {precision!r}"
                + ("; bf16 needs --backend openvino (or torch)" if precision == "bf16" else
                   "; write that precision with rtdepth compress --scheme " + str(precision)))
        self.device = "cuda" if self.provider in (CUDA, TRT) else "cpu"
        first: Any = self.provider
        if self.provider == TRT and precision == "fp16":  # TensorRT builds fp16 engines from an fp32 graph
            first = (TRT, {"trt_fp16_enable": True})
        providers = [first] if self.provider == "CPUExecutionProvider" else [first, "CPUExecutionProvider"]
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
        self.output_kind = self.info.output_kind
        focal = self.metadata.get("rtdepth.canonical_focal")
        self.canonical_focal = None if focal is None else float(focal)
        self.precision = precision or stored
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

    def graph_stats(self) -> dict[str, Any]:
        from ..bench import onnx_macs, onnx_params

        try:
            macs: int | None = onnx_macs(self.path)
        except ValueError:  # dynamic shapes the inference cannot resolve
            macs = None
        return {"params": onnx_params(self.path), "params_source": "onnx_graph", "macs": macs,
                "macs_source": "onnx_graph" if macs is not None else None}
