"""The ``openvino`` backend: an OpenVINO IR (``.xml`` + ``.bin``) or an ONNX file compiled by OpenVINO Runtime.

Precision: ``fp32`` (``INFERENCE_PRECISION_HINT=f32``), ``bf16`` (``INFERENCE_PRECISION_HINT=bf16``: AMX or
AVX-512-BF16 on Intel CPUs), ``fp16`` (``f16``: Intel GPUs, ARM, AVX-512-FP16), or the graph's own INT8 (an NNCF
post-training quantization: ``rtdepth compress --scheme ov_int8``; the remaining float layers run at the
hint). ``None`` takes the artifact's precision (``ov_bf16`` artifacts record ``bf16``). OpenVINO silently runs
a hint the hardware lacks in f32; the runtime reads back the precision the compiled model uses and reports
that as ``precision`` (``requested_precision`` keeps what was asked, ``notes`` says why they differ).

Device: ``CPU`` (default) or any device of ``ov.Core().available_devices`` (``GPU`` for Intel graphics); an
absent one is refused, listing those present. ``threads`` → ``INFERENCE_NUM_THREADS``; ``hint`` →
``PERFORMANCE_HINT`` (``LATENCY``, default: one stream, batch 1; ``THROUGHPUT``); ``config`` → any other
compile properties. A PyTorch folder or ``DepthModel`` is exported to ONNX (verified) on load.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

# OpenVINO (and NNCF, through openvino_telemetry) writes a telemetry client id under ~/intel/ on
# every run unless opted out
os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")

import numpy as np
import torch

from ..artifact import ArtifactInfo, read_artifact
from ..runtime import Runtime, RuntimeConfigError

NAME = "openvino"
FORMATS = ("openvino", "onnx")
PRECISIONS = ("fp32", "bf16", "fp16", "int8")
HINTS = ("LATENCY", "THROUGHPUT", "CUMULATIVE_THROUGHPUT")
_OV_TYPES = {"fp32": "f32", "bf16": "bf16", "fp16": "f16"}
_FROM_OV = {"f32": "fp32", "bf16": "bf16", "f16": "fp16"}


def is_available() -> bool:
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


def cpu_capabilities() -> list[str]:
    """OpenVINO's ``OPTIMIZATION_CAPABILITIES`` of the CPU (``BF16`` where it runs bf16 natively, ``FP16``…);
    ``[]`` without openvino."""
    if not is_available():
        return []
    import openvino as ov

    return [str(c) for c in ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")]


def native_precisions(device: str = "CPU") -> list[str]:
    """The precisions ``device`` computes in natively: always ``fp32``; ``bf16``/``fp16`` where OpenVINO reports
    the capability; ``int8`` where it reports ``INT8`` (used by ``--backend auto``)."""
    if not is_available():
        return []
    import openvino as ov

    caps = {str(c).upper() for c in ov.Core().get_property(device, "OPTIMIZATION_CAPABILITIES")}
    out = ["fp32"]
    out += [p for p, cap in (("bf16", "BF16"), ("fp16", "FP16"), ("int8", "INT8")) if cap in caps]
    return out


def build(source: Any, *, threads: int | None = None, device: str | None = None, precision: str | None = None,
          mode: str = "eager", **options: Any) -> "OpenVinoRuntime":
    """An :class:`OpenVinoRuntime` of an IR or ONNX artifact, or of a PyTorch folder / ``DepthModel`` exported
    to ONNX first."""
    from .convert import keep_export_alive, onnx_source

    if mode != "eager":
        where = getattr(source, "path", type(source).__name__)
        raise RuntimeConfigError(f"{where}: mode {mode!r} applies to PyTorch; OpenVINO takes device, threads, "
                                 f"precision and hint")
    if isinstance(source, ArtifactInfo) and source.format == "openvino":
        path, tmp, info = source.file, None, source
    else:
        path, tmp, _ = onnx_source(source, "openvino")
        info = source if tmp is None else read_artifact(path)
    return keep_export_alive(lambda: OpenVinoRuntime(path, threads=threads, device=device, precision=precision,
                                                     info=info, **options), tmp)


class OpenVinoRuntime(Runtime):
    """An IR or ONNX file compiled by OpenVINO (see the module docstring for the options)."""

    backend = "openvino"

    def __init__(self, path: str | os.PathLike, *, threads: int | None = None, device: str | None = None,
                 precision: str | None = None, info: ArtifactInfo | None = None, hint: str = "LATENCY",
                 config: dict[str, Any] | None = None) -> None:
        try:
            import openvino as ov
        except ImportError as err:
            raise RuntimeConfigError("the OpenVINO backend needs openvino (pip install 'rtdepth[openvino]')") from err
        path = Path(path)
        self.info = info if info is not None else read_artifact(path)
        self.path = path
        core = ov.Core()
        self.device = (device or "CPU").upper()
        if self.device.split(".")[0] not in [d.split(".")[0] for d in core.available_devices]:
            raise RuntimeConfigError(f"OpenVINO device {device!r} is not present here; available: "
                                     f"{core.available_devices}")
        if hint.upper() not in HINTS:
            raise RuntimeConfigError(f"hint must be one of {list(HINTS)}, got {hint!r}")
        if threads is not None and threads < 1:
            raise RuntimeConfigError(f"threads must be >= 1, got {threads}")
        stored = self.info.precision
        want = precision or stored
        if want not in PRECISIONS:
            raise RuntimeConfigError(f"OpenVINO runs precision {', '.join(PRECISIONS)}, not {want!r}")
        if want == "int8" and stored != "int8":
            raise RuntimeConfigError(f"{path}: this is a {stored} graph; INT8 needs a quantized one "
                                     f"(rtdepth compress MODEL --scheme ov_int8)")
        self.requested_precision = want
        # the float part's precision hint: an INT8 graph's remaining float layers, or an fp16-stored ONNX file
        # (weights decompressed on load), run at fp32 unless a precision is asked for
        compute = want if want in _OV_TYPES else "fp32"
        if precision is None and stored == "fp16":
            compute = "fp32"
        try:
            model = core.read_model(str(path))
        except Exception as err:  # openvino raises RuntimeError subclasses with the parser's message
            raise ValueError(f"{path}: OpenVINO cannot read this model ({str(err).splitlines()[0]})") from err
        if len(model.inputs) != 1:
            raise ValueError(f"{path}: expected one input (image [B,3,H,W]), the graph has {len(model.inputs)}")
        shape = model.inputs[0].get_partial_shape()
        if shape.rank.get_length() != 4 or not all(shape[i].is_static for i in (1, 2, 3)) or \
                shape[1].get_length() != 3:
            raise ValueError(f"{path}: input must be [B,3,H,W] with a static H, W; got {shape}")
        self.batch = shape[0].get_length() if shape[0].is_static else None
        self.input_size = (int(shape[2].get_length()), int(shape[3].get_length()))
        if self.info.input_size is not None and tuple(self.info.input_size) != self.input_size:
            raise ValueError(f"{self.info.meta_path or path}: input_size {list(self.info.input_size)} disagrees "
                             f"with the graph's input {list(self.input_size)}")
        props: dict[str, Any] = {"PERFORMANCE_HINT": hint.upper(), "INFERENCE_PRECISION_HINT": _OV_TYPES[compute]}
        self.threads = int(threads) if threads is not None else torch.get_num_threads()
        if self.device == "CPU":
            props["INFERENCE_NUM_THREADS"] = self.threads
        props.update(config or {})
        try:
            self.compiled = core.compile_model(model, self.device, props)
        except Exception as err:
            raise RuntimeConfigError(f"{path}: OpenVINO cannot compile for {self.device} with {props} "
                                     f"({str(err).splitlines()[0]})") from err
        effective = _FROM_OV.get(self.compiled.get_property("INFERENCE_PRECISION_HINT").get_type_name(), compute)
        self.notes: list[str] = []
        if effective != compute:
            self.notes.append(f"{compute} requested; {self.device} does not compute in it natively "
                              f"(capabilities {core.get_property(self.device, 'OPTIMIZATION_CAPABILITIES')}), "
                              f"so OpenVINO runs {effective}")
        self.compute_precision = effective
        self.precision = "int8" if stored == "int8" else effective
        self.hint = hint.upper()
        self.request = self.compiled.create_infer_request()
        self.min_depth = self.info.min_depth
        self.max_depth = self.info.max_depth
        self.output_kind = self.info.output_kind
        self.metadata = {f"rtdepth.{k}": str(v) for k, v in self.info.extra.items()}
        focal = self.metadata.get("rtdepth.canonical_focal")
        self.canonical_focal = None if focal is None else float(focal)
        self._model = model

    @property
    def name(self) -> str:
        return f"openvino/{self.device}"

    def _run(self, x: np.ndarray) -> np.ndarray:
        self.request.infer({0: x})
        return np.array(self.request.get_output_tensor(0).data, dtype=np.float32, copy=True)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        image = self._check(image, native=True)
        x = np.ascontiguousarray(image.detach().to("cpu", torch.float32).numpy())
        step = self.batch or x.shape[0]
        if x.shape[0] % step:
            raise ValueError(f"{self.path}: the graph has a static batch of {step}; got a batch of {x.shape[0]}")
        outs = [self._run(x[i:i + step]) for i in range(0, x.shape[0], step)]
        return torch.from_numpy(np.concatenate(outs) if len(outs) > 1 else outs[0])

    def graph_stats(self) -> dict[str, Any]:
        if self.path.suffix.lower() == ".onnx":
            from ..bench import onnx_macs, onnx_params

            try:
                macs: int | None = onnx_macs(self.path)
            except ValueError:
                macs = None
            return {"params": onnx_params(self.path), "params_source": "onnx_graph", "macs": macs,
                    "macs_source": "onnx_graph" if macs is not None else None}
        params, macs = ir_counts(self._model)
        return {"params": params, "params_source": "ir_graph", "macs": macs, "macs_source": "ir_graph"}


def ir_counts(model: Any) -> tuple[int, int]:
    """``(weights, MACs)`` of an OpenVINO model from its static shapes: over Convolution, GroupConvolution,
    ConvolutionBackpropData (and its group form) and MatMul, MACs as :func:`rtdepth.deploy.bench.onnx_macs`
    counts them and weights as the elements of their weight inputs (biases, norms not counted)."""
    params = macs = 0
    for op in model.get_ordered_ops():
        kind = op.get_type_name()
        if kind not in ("Convolution", "GroupConvolution", "ConvolutionBackpropData",
                        "GroupConvolutionBackpropData", "MatMul"):
            continue
        x = list(op.get_input_partial_shape(0).to_shape())
        w = list(op.get_input_partial_shape(1).to_shape())
        y = list(op.get_output_partial_shape(0).to_shape())
        wn = int(np.prod(w))
        if kind == "MatMul":
            k = x[-1] if not op.get_attributes().get("transpose_a") else x[-2]
            macs += int(np.prod(y)) * int(k)
            params += wn if op.input_value(1).get_node().get_type_name() != "Parameter" else 0
            continue
        params += wn
        if kind == "Convolution":  # w [C_out, C_in, k...]
            macs += y[0] * int(np.prod(y[1:])) * int(np.prod(w[1:]))
        elif kind == "GroupConvolution":  # w [G, C_out/G, C_in/G, k...]
            macs += y[0] * int(np.prod(y[1:])) * int(np.prod(w[2:]))
        elif kind == "ConvolutionBackpropData":  # w [C_in, C_out, k...]
            macs += x[0] * int(np.prod(x[1:])) * int(np.prod(w[1:]))
        else:  # GroupConvolutionBackpropData: w [G, C_in/G, C_out/G, k...]
            macs += x[0] * int(np.prod(x[1:])) * int(np.prod(w[2:]))
    return int(params), int(macs)
