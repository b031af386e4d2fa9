"""Precision reduction of ONNX depth models: FP16 weights and INT8 static quantisation (ONNX Runtime, QDQ).

**FP16** (:func:`convert_fp16`): ``onnxruntime.transformers.float16.convert_float_to_float16`` with
``keep_io_types=True`` — initialisers and activations in float16, the ``image`` input and ``depth`` output stay
float32 (a Cast at each end), so callers feed the same float32 RGB. The file is about half the size. ORT's CPU
provider has few float16 kernels: at session creation it wraps the fp16 nodes it cannot run in Casts back to
float32 (``InsertCastTransformer``), so on CPU an fp16 model computes in fp32 plus the casts — smaller on disk,
not faster (measured in ``docs/BENCHMARKS.md``).

**INT8** (:func:`quantize_int8`): static post-training quantisation in QDQ format after ORT's
``quant_pre_process`` (shape inference + graph optimisation), calibrated on real images through
:func:`calibration_reader`. Weights are ``QInt8`` per output channel (symmetric), activations ``QUInt8``
(asymmetric) by default: u8 × s8 is the operand pair of the VNNI instruction (``vpdpbusd``) and of AMX-INT8
``tdpbusd``, and ORT's x86 QLinearConv kernels run it natively, whereas s8 × s8 takes a slower path (slower than
fp32 on SPEED: the ``int8 s8s8`` rows of docs/BENCHMARKS.md). Activation ranges come
from Percentile (default: the 99.999th percentile of |x|), MinMax or Entropy calibration
(:func:`calibrate_ranges`). The depth head — the last convolution and everything after it (the logits → depth
mapping ``min + (max − min)·σ(z)``) — is kept in float by default: an 8-bit depth has a step of (max − min)/255 ≈
4 cm over 0.1–10 m (40 % of a 10 cm depth), and these nodes cost nothing (``exclude="none"`` quantises them; its
effect is in ``docs/BENCHMARKS.md``).
"""

from __future__ import annotations

import contextlib
import io
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import torch

from ..utils import atomic_path
from ..models.predict import resize_image

CALIBRATION_METHODS = ("minmax", "entropy", "percentile")
DEFAULT_METHOD = "percentile"  # measured: keeps SPEED's REL best, lowest deviation (docs/BENCHMARKS.md)
QUANT_TYPES = ("quint8", "qint8")
EXCLUDE_PRESETS = ("head", "none")
QDQ_OPS = ("QuantizeLinear", "DequantizeLinear")


def _ort_method(name: str) -> Any:
    from onnxruntime.quantization import CalibrationMethod

    methods = {"minmax": CalibrationMethod.MinMax, "entropy": CalibrationMethod.Entropy,
               "percentile": CalibrationMethod.Percentile}
    if name not in methods:
        raise ValueError(f"calibration method must be one of {list(CALIBRATION_METHODS)}, got {name!r}")
    return methods[name]


def _ort_type(name: str, what: str) -> Any:
    from onnxruntime.quantization import QuantType

    types = {"quint8": QuantType.QUInt8, "qint8": QuantType.QInt8}
    if name not in types:
        raise ValueError(f"{what} must be one of {list(QUANT_TYPES)}, got {name!r}")
    return types[name]


# --- ONNX helpers ------------------------------------------------------------------------------------------
def load_onnx(path: str | os.PathLike) -> Any:
    """The ``onnx.ModelProto`` at ``path`` with any external data loaded (a clear error if unreadable)."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such ONNX file")
    try:
        return onnx.load(str(path))
    except Exception as err:  # onnx raises DecodeError, ValidationError, OSError…
        raise ValueError(f"{path}: not a readable ONNX model ({err})") from err


def save_onnx(proto: Any, path: str | os.PathLike) -> Path:
    """Write ``proto`` to ``path`` as one self-contained file (atomically)."""
    import onnx

    path = Path(path)
    with atomic_path(path) as tmp:
        onnx.save(proto, str(tmp))
    return path


def set_metadata(proto: Any, values: dict[str, str]) -> None:
    """Set (replace) ``metadata_props`` entries of ``proto``."""
    keep = [(p.key, p.value) for p in proto.metadata_props if p.key not in values]
    del proto.metadata_props[:]
    for k, v in keep + list(values.items()):
        proto.metadata_props.add(key=k, value=str(v))


def input_name(proto: Any) -> str:
    """The single graph input's name (initialisers excluded)."""
    inits = {t.name for t in proto.graph.initializer}
    names = [i.name for i in proto.graph.input if i.name not in inits]
    if len(names) != 1:
        raise ValueError(f"expected one graph input (image), got {names}")
    return names[0]


def head_nodes(proto: Any) -> list[str]:
    """Names of the output head: walking back from the graph output through non-convolution nodes (the
    logits → depth mapping) to the last ``Conv``/``ConvTranspose``/``Gemm``/``MatMul``, which is included."""
    producers = {out: n for n in proto.graph.node for out in n.output}
    inits = {t.name for t in proto.graph.initializer}
    heavy = {"Conv", "ConvTranspose", "Gemm", "MatMul"}
    seen: list[str] = []
    stack = [o.name for o in proto.graph.output]
    visited: set[str] = set()
    while stack:
        tensor = stack.pop()
        node = producers.get(tensor)
        if node is None or node.name in visited or node.op_type == "Constant":
            continue
        visited.add(node.name)
        seen.append(node.name)
        if node.op_type in heavy:
            continue
        stack.extend(i for i in node.input if i and i not in inits)
    return seen


def count_ops(proto: Any) -> dict[str, int]:
    """``{op_type: count}`` of the graph's nodes."""
    out: dict[str, int] = {}
    for n in proto.graph.node:
        out[n.op_type] = out.get(n.op_type, 0) + 1
    return out


# --- FP16 --------------------------------------------------------------------------------------------------
def convert_fp16(src: str | os.PathLike, dst: str | os.PathLike, keep_io_types: bool = True) -> Path:
    """Convert the float32 ONNX model ``src`` to float16 weights and activations at ``dst`` (see module doc)."""
    from onnxruntime.transformers.float16 import convert_float_to_float16

    proto = load_onnx(src)
    half = convert_float_to_float16(proto, keep_io_types=keep_io_types)
    set_metadata(half, {"rtdepth.precision": "fp16"})
    return save_onnx(half, dst)


# --- calibration data --------------------------------------------------------------------------------------
def calibration_images(dataset: Any, size: tuple[int, int], n: int) -> tuple[np.ndarray, list[str]]:
    """``n`` images of ``dataset`` (contract samples), evenly spaced over it, resized bilinearly
    (align_corners=False, as the runtimes do) to ``size = (H, W)``: float32 ``[n,3,H,W]`` and their names."""
    if n < 1:
        raise ValueError(f"need at least one calibration sample, got {n}")
    total = len(dataset)
    if total == 0:
        raise ValueError("the calibration dataset is empty")
    idx = sorted(set(int(round(v)) for v in np.linspace(0, total - 1, min(n, total))))
    images, names = [], []
    for i in idx:
        s = dataset[i]
        img = s["image"] if isinstance(s, dict) else s
        if not isinstance(img, torch.Tensor) or img.ndim != 3 or img.shape[0] != 3:
            raise ValueError(f"calibration item {i}: 'image' must be a [3,H,W] tensor, got "
                             f"{tuple(img.shape) if isinstance(img, torch.Tensor) else type(img).__name__}")
        images.append(resize_image(img[None].float(), tuple(size))[0].numpy())
        names.append(str(s.get("meta", {}).get("name", f"#{i}")) if isinstance(s, dict) else f"#{i}")
    return np.stack(images).astype(np.float32), names


def calibration_reader(images: np.ndarray, name: str = "image") -> Any:
    """An ONNX Runtime ``CalibrationDataReader`` feeding ``images [N,3,H,W]`` one at a time as ``{name: x}``
    (the class is built on first use, so that this module imports without onnxruntime)."""
    from onnxruntime.quantization import CalibrationDataReader

    class ImageCalibrationReader(CalibrationDataReader):
        def __init__(self, images: np.ndarray, name: str) -> None:
            arr = np.asarray(images, dtype=np.float32)
            if arr.ndim != 4 or arr.shape[1] != 3 or arr.shape[0] == 0:
                raise ValueError(f"calibration images must be [N,3,H,W] with N >= 1, got {arr.shape}")
            self.images, self.name, self._i = arr, name, 0

            self._end = len(arr)

        def get_next(self) -> dict[str, np.ndarray] | None:
            if self._i >= self._end:
                return None
            self._i += 1
            return {self.name: self.images[self._i - 1:self._i]}

        def rewind(self) -> None:
            self._i = 0

        def set_range(self, start_index: int, end_index: int) -> None:
            """Serve images ``[start_index, end_index)`` next (ORT's strided calibration)."""
            self._i, self._end = int(start_index), min(int(end_index), len(self.images))

        def __len__(self) -> int:
            return len(self.images)

    return ImageCalibrationReader(images, name)


def activation_bytes(model: str | os.PathLike) -> int:
    """Bytes of every float tensor one image produces in the ONNX graph at ``model`` (shape inference; dynamic
    dimensions count as 1) — what ORT's calibrators hold per image, since they output every tensor."""
    import onnx

    proto = onnx.shape_inference.infer_shapes(onnx.load(str(model), load_external_data=False))
    floats = {onnx.TensorProto.FLOAT: 4, onnx.TensorProto.FLOAT16: 2, onnx.TensorProto.DOUBLE: 8}
    total = 0
    for vi in [*proto.graph.value_info, *proto.graph.output]:
        t = vi.type.tensor_type
        if t.elem_type in floats:
            total += floats[t.elem_type] * int(np.prod([d.dim_value if d.HasField("dim_value") else 1
                                                        for d in t.shape.dim]))
    return total


def calibrate_ranges(model: str | os.PathLike, images: np.ndarray, cache: str | os.PathLike, *,
                     method: str = DEFAULT_METHOD, percentile: float = 99.999, num_bins: int | None = None,
                     input: str = "image", memory_mb: float = 2048.0) -> Path:
    """Calibrate the activation ranges of the ONNX model at ``model`` on ``images`` and save them to the JSON
    ``cache`` that ``quantize_static(calibration_cache_path=…)`` reads.

    Run here rather than inside ``quantize_static`` for two reasons: ``quantize_static`` cannot set the
    histogram size, and its default for Entropy (128 bins = 128 quantised bins) leaves no threshold to search,
    so "entropy" silently equals MinMax; we use ``num_bins`` = 512 bins for Entropy (TensorRT's KL calibration
    uses 2048; ORT's pure-Python KL search over 2048 bins took 290 s for SPEED here, 512 a fraction of that)
    and 2048 for Percentile, each against 128 quantised levels. And images go through in chunks (ranges and
    histograms are merged across chunks) of at most 8 images and at most ``memory_mb`` of stored intermediate
    outputs (:func:`activation_bytes` per image): the calibrators keep every tensor of every image of a chunk,
    which for EMTNet at 192×640 is gigabytes per image. MinMax: the min/max of each tensor over all images; Percentile: the ``percentile``-th percentile of
    |x| (symmetric); Entropy: the threshold minimising the KL divergence between the histogram and its
    128-level quantisation.
    """
    import tempfile

    from onnxruntime.quantization.calibrate import create_calibrator, save_tensors_data

    cal_method = _ort_method(method)
    opts: dict[str, Any] = {}
    if method == "entropy":
        opts = {"num_bins": int(num_bins or 512), "num_quantized_bins": 128}
    elif method == "percentile":
        if not 0.0 < percentile <= 100.0:
            raise ValueError(f"percentile must lie in (0, 100], got {percentile}")
        opts = {"num_bins": int(num_bins or 2048), "percentile": float(percentile)}
    reader = calibration_reader(images, input)
    n = len(reader)
    per_image = max(activation_bytes(model), 1)
    chunk = int(max(1, min(n, 8, memory_mb * 2**20 // per_image)))
    with tempfile.TemporaryDirectory(prefix="rtdepth-calib-") as tmp:
        calibrator = create_calibrator(Path(model), None, augmented_model_path=str(Path(tmp) / "augmented.onnx"),
                                       calibrate_method=cal_method, extra_options=opts)
        with contextlib.redirect_stdout(io.StringIO()):  # the histogram calibrators print as they go
            for start in range(0, n, chunk):
                reader.set_range(start, start + chunk)
                calibrator.collect_data(reader)
            ranges = calibrator.compute_data()
        del calibrator
    cache = Path(cache)
    save_tensors_data(ranges, cache)
    return cache


# --- INT8 --------------------------------------------------------------------------------------------------
@dataclass
class QuantizeReport:
    """How :func:`quantize_int8` quantised a model."""

    method: str
    activation_type: str
    weight_type: str
    per_channel: bool
    samples: int
    nodes_excluded: list[str]
    ops_before: dict[str, int]
    ops_after: dict[str, int] = field(default_factory=dict)
    reduce_range: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def cpu_has_vnni() -> bool:
    """Whether this x86 CPU has an 8-bit dot-product instruction (AVX-512-VNNI, AVX-VNNI or AMX-INT8); ``True``
    where /proc/cpuinfo cannot be read (not an x86 Linux: no saturation issue to work around)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                return bool(flags & {"avx512_vnni", "avx_vnni", "amx_int8"}) or "avx2" not in flags
    except OSError:
        pass
    return True


def quantize_int8(src: str | os.PathLike, dst: str | os.PathLike, images: np.ndarray, *,
                  method: str = DEFAULT_METHOD, per_channel: bool = True, activation_type: str = "quint8",
                  weight_type: str = "qint8", exclude: str | Sequence[str] = "head",
                  percentile: float = 99.999, reduce_range: bool | None = None) -> QuantizeReport:
    """Statically quantise the float32 ONNX model ``src`` to INT8 (QDQ) at ``dst``, calibrated on ``images``.

    ``exclude``: ``"head"`` (default: :func:`head_nodes` stay float), ``"none"``, or a list of node names.
    ``percentile`` is used by ``method="percentile"``. ``reduce_range`` quantizes weights to 7 bits; ``None``
    turns it on where the CPU has no VNNI (:func:`cpu_has_vnni`): there ORT's u8×s8 kernels multiply-add pairs
    with ``vpmaddubsw``, whose int16 sums saturate at full 8-bit range (ORT's documented remedy).
    """
    import tempfile

    from onnxruntime.quantization import QuantFormat, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    cal_method = _ort_method(method)
    act, wt = _ort_type(activation_type, "activation_type"), _ort_type(weight_type, "weight_type")
    proto = load_onnx(src)
    ops_before = count_ops(proto)
    name = input_name(proto)
    with tempfile.TemporaryDirectory(prefix="rtdepth-int8-") as tmp:
        pre, plain = Path(tmp) / "pre.onnx", Path(tmp) / "src.onnx"
        save_onnx(proto, plain)  # one self-contained file (a ModelProto argument breaks on external data)
        quant_pre_process(str(plain), str(pre), skip_symbolic_shape=True)
        pre_proto = load_onnx(pre)
        if isinstance(exclude, str):
            if exclude not in EXCLUDE_PRESETS:
                raise ValueError(f"exclude must be one of {list(EXCLUDE_PRESETS)} or a list of node names, "
                                 f"got {exclude!r}")
            excluded = head_nodes(pre_proto) if exclude == "head" else []
        else:
            known = {n.name for n in pre_proto.graph.node}
            excluded = list(exclude)
            missing = [n for n in excluded if n not in known]
            if missing:
                raise ValueError(f"nodes_to_exclude {missing} are not nodes of the pre-processed graph of {src}")
        cache = Path(tmp) / "ranges.json"
        calibrate_ranges(pre, images, cache, method=method, percentile=percentile, input=name)
        out = Path(tmp) / "int8.onnx"
        # BatchNormalization (SPEED keeps three, after the raw depthwise skips) has rank-1 weights: channel axis 0
        extra = {"QDQOpTypePerChannelSupportToAxis": {"BatchNormalization": 0}}
        if reduce_range is None:
            reduce_range = activation_type == "quint8" and not cpu_has_vnni()
        quantize_static(str(pre), str(out), None, quant_format=QuantFormat.QDQ, per_channel=per_channel,
                        reduce_range=bool(reduce_range), activation_type=act, weight_type=wt,
                        calibrate_method=cal_method, nodes_to_exclude=excluded, calibration_cache_path=cache,
                        extra_options=extra)
        q = load_onnx(out)
    meta = {p.key: p.value for p in proto.metadata_props}
    meta["rtdepth.precision"] = "int8"
    set_metadata(q, meta)
    save_onnx(q, dst)
    return QuantizeReport(method=method, activation_type=activation_type, weight_type=weight_type,
                          per_channel=per_channel, samples=int(len(images)), nodes_excluded=excluded,
                          ops_before=ops_before, ops_after=count_ops(q), reduce_range=bool(reduce_range))


def weight_quant_axes(proto: Any) -> dict[str, tuple[int | None, int]]:
    """For each DequantizeLinear of an initialiser (a quantised weight): ``(axis, number of scales)`` —
    per-channel weights have an axis and one scale per output channel."""
    inits = {t.name: t for t in proto.graph.initializer}
    out: dict[str, tuple[int | None, int]] = {}
    for n in proto.graph.node:
        if n.op_type != "DequantizeLinear" or n.input[0] not in inits:
            continue
        axis = next((a.i for a in n.attribute if a.name == "axis"), None)
        scale = inits.get(n.input[1])
        count = int(np.prod(scale.dims)) if scale is not None and len(scale.dims) else 1
        out[n.input[0]] = (axis, count)
    return out


def run_onnx(path: str | os.PathLike, images: Iterable[np.ndarray] | np.ndarray, threads: int = 1) -> np.ndarray:
    """Outputs of the ONNX model at ``path`` (CPU) for ``images [N,3,H,W]`` (one at a time), stacked."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.log_severity_level = 3
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    return np.concatenate([sess.run(None, {name: np.asarray(x, np.float32)[None]})[0] for x in images])


__all__ = [
    "CALIBRATION_METHODS",
    "QuantizeReport",
    "calibrate_ranges",
    "calibration_images",
    "calibration_reader",
    "convert_fp16",
    "count_ops",
    "head_nodes",
    "load_onnx",
    "quantize_int8",
    "run_onnx",
    "save_onnx",
    "weight_quant_axes",
]
