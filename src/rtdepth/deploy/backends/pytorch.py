"""The ``torch`` backend: a ``DepthModel`` (or a PyTorch model folder) run by PyTorch.

Modes (CPU and CUDA):

==================  ==================================================================================
``eager``           the module as is, under ``torch.inference_mode``
``channels_last``   eager with weights and input in channels-last memory format (oneDNN's preferred layout)
``jit``             ``torch.jit.trace`` → ``torch.jit.freeze`` (folds BatchNorm into convolutions,
                    constants inlined), channels-last (``optimize_for_inference`` is left out: its MKL-DNN
                    layout conversions made SPEED slower)
``compile``         ``torch.compile`` with Inductor freezing, channels-last (needs a C++ compiler; compiles
                    at load — a minute or more)
``bf16``            eager, channels-last, precision ``bf16`` (kept for the mode lists of older results)
``jit_bf16``        ``jit`` traced under bf16 autocast (bf16 weights frozen into the graph)
==================  ==================================================================================

Precisions: ``fp32``; ``bf16`` = ``torch.autocast(device, torch.bfloat16)`` (AMX / AVX-512-BF16 on a CPU,
tensor cores on CUDA); ``fp16`` = ``torch.autocast("cuda", torch.float16)``, CUDA only (a CPU has no fast fp16
convolutions: it is refused there). ``device``: ``cpu`` or ``cuda[:i]`` (refused, with the reason, where CUDA
is absent). A PyTorch fp16 *folder* is upcast to fp32 on load. A :class:`TorchRuntime` takes over the module it
is given (``eval()``, fp32, moved to the device and, for the channels-last modes, to that memory format — in
place, as ``nn.Module.to`` does).
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from torch import nn

from ..artifact import ArtifactInfo
from ..runtime import Runtime, RuntimeConfigError, load_torch_model

NAME = "torch"
FORMATS = ("torch",)
PRECISIONS = ("fp32", "bf16", "fp16")
TORCH_MODES = ("eager", "channels_last", "jit", "compile", "bf16", "jit_bf16")


def is_available() -> bool:
    return True


def resolve_device(device: str | None) -> str:
    """``None``/``cpu`` → ``cpu``; ``cuda``/``cuda:i`` → itself where CUDA is present, else
    :class:`RuntimeConfigError` saying so; anything else (an ONNX Runtime provider) is refused by name."""
    if device is None or device.lower() in ("cpu", "cpuexecutionprovider"):
        return "cpu"
    d = device.lower()
    if d in ("cuda", "cudaexecutionprovider") or d.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise RuntimeConfigError(f"device {device!r}: CUDA is not available to this PyTorch "
                                     f"({torch.__version__}, no GPU or a CPU-only build)")
        return "cuda" if d == "cudaexecutionprovider" else d
    raise RuntimeConfigError(f"device {device!r} does not apply to a PyTorch model (use 'cpu' or 'cuda'; execution "
                             f"providers such as TensorRT need --backend onnxruntime)")


def _compute_precision(mode: str, precision: str | None, device: torch.device) -> str:
    implied = "bf16" if mode in ("bf16", "jit_bf16") else None
    want = precision or implied or "fp32"
    if implied and want != implied:
        raise RuntimeConfigError(f"mode {mode!r} computes in bf16; it cannot run at precision {want!r}")
    if want not in PRECISIONS:
        raise RuntimeConfigError(f"PyTorch runs precision fp32, bf16 or fp16 (CUDA), not {want!r}"
                                 + ("; INT8 artifacts run on onnxruntime or openvino" if want == "int8" else ""))
    if want == "fp16" and device.type != "cuda":
        raise RuntimeConfigError("precision 'fp16' on PyTorch needs CUDA (a CPU has no fast fp16 convolutions); "
                                 "use bf16 on the CPU")
    return want


def build(source: Any, *, threads: int | None = None, device: str | None = None, precision: str | None = None,
          mode: str = "eager", input_size: tuple[int, int] | None = None, **options: Any) -> "TorchRuntime":
    """A :class:`TorchRuntime` of a ``DepthModel`` or a PyTorch-folder :class:`ArtifactInfo`."""
    if options:
        raise RuntimeConfigError(f"options {sorted(options)} apply to ONNX Runtime or OpenVINO, not to a PyTorch model")
    dev = resolve_device(device)
    if isinstance(source, nn.Module):
        return TorchRuntime(source, mode=mode, threads=threads, device=dev, precision=precision,
                            input_size=input_size)
    if source.format != "torch":
        raise RuntimeConfigError(f"{source.path}: PyTorch cannot run a {source.format!r} artifact (use "
                                 f"--backend {'onnxruntime or openvino' if source.format == 'onnx' else 'openvino'})")
    model = load_torch_model(source.file, map_location=dev)
    if source.input_size is None:
        source.input_size = tuple(model.input_size)  # type: ignore[assignment]
        source.min_depth, source.max_depth = float(model.min_depth), float(model.max_depth)
        source.output_kind = getattr(model, "output_kind", "metric")
    return TorchRuntime(model, mode=mode, threads=threads, device=dev, info=source, precision=precision,
                        input_size=input_size)


class TorchRuntime(Runtime):
    """A ``DepthModel`` run by PyTorch in one of :data:`TORCH_MODES` (``input_size`` overrides the model's
    native size: the size it is traced at and ``forward`` expects) at ``precision`` ``fp32``, ``bf16``
    (autocast, CPU or CUDA) or ``fp16`` (autocast, CUDA only)."""

    backend = "torch"

    def __init__(self, model: nn.Module, *, mode: str = "eager", threads: int | None = None,
                 device: str = "cpu", info: ArtifactInfo | None = None,
                 input_size: tuple[int, int] | None = None, precision: str | None = None) -> None:
        if mode not in TORCH_MODES:
            raise RuntimeConfigError(f"unknown PyTorch mode {mode!r}; choose one of {list(TORCH_MODES)}")
        self.device = str(torch.device(device))
        self.compute = _compute_precision(mode, precision, torch.device(device))
        if not hasattr(model, "input_size"):
            raise TypeError(f"{type(model).__name__}: a runtime needs a DepthModel (with input_size)")
        if threads is not None:
            if threads < 1:
                raise RuntimeConfigError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(int(threads))
        self.threads = torch.get_num_threads()
        self.mode = mode
        self._device = torch.device(device)
        self.info = info
        self.model = model.float().eval().to(self._device)
        size = model.input_size if input_size is None else input_size
        if len(size) != 2 or min(size) <= 0:
            raise RuntimeConfigError(f"input_size must be (H, W) with positive sides, got {size}")
        self.input_size = (int(size[0]), int(size[1]))
        self.min_depth = float(model.min_depth)
        self.max_depth = float(model.max_depth)
        self.output_kind = getattr(model, "output_kind", "metric")
        self.canonical_focal = getattr(model, "canonical_focal", None)
        self.stored_precision = info.precision if info is not None else "fp32"
        # an fp16 folder computes in fp32 here, but it is the artifact's precision that names it
        self.precision = self.compute if self.compute != "fp32" else self.stored_precision
        self.channels_last = mode in ("channels_last", "jit", "compile", "bf16", "jit_bf16")
        self.autocast = self.compute in ("bf16", "fp16")
        self._fn = self._build()

    @property
    def name(self) -> str:
        return f"torch/{self.mode}"

    def _autocast(self):
        if self.autocast:
            dtype = torch.bfloat16 if self.compute == "bf16" else torch.float16
            return torch.autocast(device_type=self._device.type, dtype=dtype)
        return torch.autocast(device_type=self._device.type, enabled=False)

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
            # its MKL-DNN layout conversions around every convolution made SPEED slower (docs/BENCHMARKS.md)
            frozen = torch.jit.freeze(traced.eval())
            frozen(example)  # the first calls run the profiling executor's optimisation passes
            frozen(example)
        return frozen

    def _example(self) -> torch.Tensor:
        x = torch.rand(1, 3, *self.input_size, device=self._device)
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        image = self._check(image, native=True)
        x = image.to(device=self._device, dtype=torch.float32)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        with torch.inference_mode(), self._autocast():
            if self.mode in ("jit", "jit_bf16") and x.shape[0] != 1:
                out = torch.cat([self._fn(x[i:i + 1]) for i in range(x.shape[0])])  # traced at batch 1
            else:
                out = self._fn(x)
        return out.float().contiguous().cpu()

    def graph_stats(self) -> dict[str, Any]:
        from ...models import count_macs, count_parameters

        return {"params": count_parameters(self.model), "params_source": "torch",
                "macs": count_macs(self.model, self.input_size), "macs_source": "torch"}
