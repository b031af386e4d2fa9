"""OpenVINO artifacts: an ONNX export turned into an IR (``.xml`` + ``.bin``), quantized to INT8 with NNCF's
post-training quantization, or kept fp32 for a bf16 runtime.

INT8 (``nncf.quantize``): NNCF inserts FakeQuantize nodes on the inputs of convolutions and matmuls (weights
symmetric per output channel, activations with ranges from the calibration images: min/max of the
``subset_size`` images, the ``mixed`` preset making activations asymmetric) and applies fast bias correction,
so that the mean of each quantized layer's output matches the float one. OpenVINO's CPU plug-in then runs the
quantized layers in u8×s8 (VNNI / AMX-INT8 where present). ``exclude="head"`` keeps the output head in float
(:func:`head_ops`, as :func:`rtdepth.deploy.quantize.head_nodes` does for ONNX Runtime): the last convolution
maps features to log-depth, and its rounding errors land directly on the depth.

bf16 needs no conversion: an fp32 IR whose artifact records ``precision: bf16`` is compiled with
``INFERENCE_PRECISION_HINT=bf16`` by :mod:`rtdepth.deploy.backends.openvino`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

# OpenVINO (and NNCF, through openvino_telemetry) writes a telemetry client id under ~/intel/ on
# every run unless opted out
os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")

import numpy as np

HEAVY_OPS = ("Convolution", "GroupConvolution", "ConvolutionBackpropData", "GroupConvolutionBackpropData",
             "MatMul")
PRESETS = ("mixed", "performance")


@dataclass
class OvQuantReport:
    """What :func:`quantize_ov_int8` did."""

    samples: int
    preset: str
    excluded: list[str]
    fake_quantize: int
    subset_size: int


def read_ov_model(path: str | os.PathLike) -> Any:
    """An ``openvino.Model`` from an ONNX file or an IR; errors name the file."""
    import openvino as ov

    try:
        return ov.Core().read_model(str(path))
    except Exception as err:  # openvino raises RuntimeError subclasses
        raise ValueError(f"{path}: OpenVINO cannot read this model ({str(err).splitlines()[0]})") from err


def head_ops(model: Any) -> list[str]:
    """Friendly names of the output head of an ``openvino.Model``: from each Result back through light ops to
    the last convolution / matmul, which is included."""
    seen: list[str] = []
    stack = [r.input_value(0).get_node() for r in model.get_results()]
    visited: set[str] = set()
    while stack:
        node = stack.pop()
        name = node.get_friendly_name()
        kind = node.get_type_name()
        if name in visited or kind in ("Constant", "Parameter", "ShapeOf", "ShapeOf_3"):
            continue
        visited.add(name)
        seen.append(name)
        if kind in HEAVY_OPS:
            continue
        stack.extend(v.get_node() for v in node.input_values())
    return seen


def count_op_types(model: Any) -> dict[str, int]:
    """``{op type: count}`` of an ``openvino.Model``."""
    out: dict[str, int] = {}
    for op in model.get_ordered_ops():
        out[op.get_type_name()] = out.get(op.get_type_name(), 0) + 1
    return out


def set_rt_metadata(model: Any, values: dict[str, str]) -> None:
    """Store ``rtdepth.*`` string values in the model's ``rt_info`` (saved inside the IR's .xml), where
    :func:`rtdepth.deploy.artifact.read_ir_metadata` reads them back."""
    for key, value in values.items():
        short = key[len("rtdepth."):] if key.startswith("rtdepth.") else key
        model.set_rt_info(str(value), ["rtdepth", short])


def save_ir(model: Any, path: str | os.PathLike, *, compress_to_fp16: bool = False) -> Path:
    """Write ``model`` as ``path`` (.xml) + its .bin; fp32 weights unless ``compress_to_fp16``. Never over the
    IR the model was read from: OpenVINO memory-maps the weights it reads, and rewriting that .bin under the
    mapping crashes the process."""
    import openvino as ov

    path = Path(path)
    if path.suffix.lower() != ".xml":
        raise ValueError(f"{path}: an OpenVINO IR is written as NAME.xml (+ NAME.bin)")
    path.parent.mkdir(parents=True, exist_ok=True)
    ov.save_model(model, str(path), compress_to_fp16=compress_to_fp16)
    return path


def quantize_ov_int8(src: str | os.PathLike, dst: str | os.PathLike, images: np.ndarray, *,
                     exclude: str | Sequence[str] = "head", preset: str = "mixed",
                     fast_bias_correction: bool = True, metadata: dict[str, str] | None = None) -> OvQuantReport:
    """Quantize the ONNX/IR model ``src`` to INT8 with NNCF, calibrated on ``images`` (``[N,3,H,W]`` float32 in
    [0, 1], at the model's input size), and write the IR ``dst`` (.xml). ``exclude``: ``"head"``, ``"none"`` or
    op names kept in float; ``preset``: ``mixed`` (asymmetric activations) or ``performance`` (symmetric);
    ``metadata``: ``rtdepth.*`` values stored in the IR's rt_info (:func:`set_rt_metadata`)."""
    import nncf

    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {list(PRESETS)}, got {preset!r}")
    images = np.asarray(images, dtype=np.float32)
    if images.ndim != 4 or images.shape[1] != 3 or len(images) == 0:
        raise ValueError(f"calibration images must be [N,3,H,W] with N >= 1, got {images.shape}")
    model = read_ov_model(src)
    if exclude == "head":
        names = head_ops(model)
    elif exclude == "none" or not exclude:
        names = []
    else:
        names = [exclude] if isinstance(exclude, str) else list(exclude)
    dataset = nncf.Dataset([images[i:i + 1] for i in range(len(images))])
    scope = nncf.IgnoredScope(names=names, validate=False) if names else None
    kwargs: dict[str, Any] = {"subset_size": len(images), "fast_bias_correction": fast_bias_correction,
                              "preset": nncf.QuantizationPreset.MIXED if preset == "mixed"
                              else nncf.QuantizationPreset.PERFORMANCE}
    if scope is not None:
        kwargs["ignored_scope"] = scope
    quantized = nncf.quantize(model, dataset, **kwargs)
    if metadata:
        set_rt_metadata(quantized, metadata)
    save_ir(quantized, dst)
    return OvQuantReport(samples=len(images), preset=preset, excluded=names,
                         fake_quantize=count_op_types(quantized).get("FakeQuantize", 0), subset_size=len(images))


__all__ = ["OvQuantReport", "count_op_types", "head_ops", "quantize_ov_int8", "read_ov_model", "save_ir",
           "set_rt_metadata"]
