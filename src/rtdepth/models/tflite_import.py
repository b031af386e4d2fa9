"""Read a TFLite flatbuffer and load its convolutions into a PyTorch FastDepth (the published NYU weights).

:func:`read_tflite` parses the file with the pure-Python ``tflite`` schema package (the ``tflite`` extra; no
TensorFlow, no interpreter): every tensor with its shape, type, quantisation and constant data, every operator
with its inputs, outputs and options. :func:`dequantize` turns a quantised constant into float32,

    w = s_c · (q − z_c)        (per channel c along ``quantized_dimension``; per tensor when one scale),

which is also how the int32 biases of a full-integer file decode: their scale is ``s_in · s_w,c``, stored in
the bias tensor itself. Layouts: a TFLite ``CONV_2D`` kernel is OHWI, PyTorch's OIHW
(:func:`conv_weight_to_torch`); a ``DEPTHWISE_CONV_2D`` kernel is 1HWC (multiplier 1), PyTorch's C1HW
(:func:`depthwise_weight_to_torch`). A full-integer converter folds each BatchNorm into the conv before it, so
the file's convs carry biases and there is no BN to load (the model's ``batchnorm=False``).

:func:`fastdepth_from_tflite` checks that the graph is FastDepth's — the convs in the order of the PyTorch
modules with the same kernels, strides and widths, each 3×3/5×5 conv fed by a symmetric ``PAD`` of (k − 1)/2
(PyTorch's padding; TFLite's own ``SAME`` would pad stride-2 layers bottom/right only), ReLU6 in the encoder and
ReLU in the decoder and head, ``RESIZE_NEAREST_NEIGHBOR`` ×2 with ``align_corners = half_pixel_centers = False``
(source pixel ⌊i/2⌋, PyTorch's ``nearest``), three ``ADD`` skips from encoder layers 5, 3, 1, input scale 1/255
(RGB in [0, 1], no mean/std) — and builds the ``fastdepth_nyu`` variant with the file's channel widths.
"""

from __future__ import annotations

import inspect
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

#: TFLite ``TensorType`` → numpy dtype (the types a depth network's constants use)
TENSOR_TYPES = {0: np.float32, 1: np.float16, 2: np.int32, 3: np.uint8, 4: np.int64, 7: np.int16, 9: np.int8}
#: TFLite ``ActivationFunctionType``
ACTIVATIONS = {0: "none", 1: "relu", 2: "relu_n1_to_1", 3: "relu6", 4: "tanh"}
#: TFLite ``Padding``
PADDINGS = {0: "same", 1: "valid"}


@dataclass
class Tensor:
    """One tensor of the graph: ``data`` holds a constant's raw values (None for activations)."""

    index: int
    name: str
    shape: tuple[int, ...]
    dtype: Any
    scale: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    zero_point: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    quantized_dimension: int = 0
    data: np.ndarray | None = None


@dataclass
class Op:
    """One operator: its builtin name, input/output tensor indices (-1: an omitted optional input), options."""

    kind: str
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    options: dict[str, Any]


@dataclass
class Graph:
    """The first subgraph of a TFLite model."""

    tensors: list[Tensor]
    ops: list[Op]
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]

    def producer(self, tensor: int) -> Op | None:
        """The op that writes ``tensor`` (None for a graph input or a constant)."""
        return next((op for op in self.ops if tensor in op.outputs), None)


def _schema():
    try:
        import tflite
    except ImportError as err:  # an optional extra
        raise ImportError("reading .tflite files needs the 'tflite' package: pip install 'rtdepth[tflite]'") from err
    return tflite


def _options(tfl: Any, kind: str, op: Any) -> dict[str, Any]:
    table = op.BuiltinOptions()
    if table is None:
        return {}
    if kind in ("CONV_2D", "DEPTHWISE_CONV_2D"):
        o = (tfl.Conv2DOptions if kind == "CONV_2D" else tfl.DepthwiseConv2DOptions)()
        o.Init(table.Bytes, table.Pos)
        out = {"padding": PADDINGS.get(o.Padding(), str(o.Padding())), "stride": (o.StrideH(), o.StrideW()),
               "dilation": (o.DilationHFactor(), o.DilationWFactor()),
               "activation": ACTIVATIONS.get(o.FusedActivationFunction(), str(o.FusedActivationFunction()))}
        if kind == "DEPTHWISE_CONV_2D":
            out["depth_multiplier"] = o.DepthMultiplier()
        return out
    if kind == "RESIZE_NEAREST_NEIGHBOR":
        o = tfl.ResizeNearestNeighborOptions()
        o.Init(table.Bytes, table.Pos)
        return {"align_corners": bool(o.AlignCorners()), "half_pixel_centers": bool(o.HalfPixelCenters())}
    if kind == "ADD":
        o = tfl.AddOptions()
        o.Init(table.Bytes, table.Pos)
        return {"activation": ACTIVATIONS.get(o.FusedActivationFunction(), str(o.FusedActivationFunction()))}
    return {}


def read_tflite(path: str | os.PathLike) -> Graph:
    """Parse the TFLite file ``path`` (its first subgraph); ``ValueError`` naming the file when it is not one."""
    tfl = _schema()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such TFLite file")
    buf = path.read_bytes()
    if len(buf) < 8 or buf[4:8] != b"TFL3":
        raise ValueError(f"{path}: not a TFLite flatbuffer (file identifier {buf[4:8]!r}, expected b'TFL3')")
    model = tfl.Model.GetRootAsModel(buf, 0)
    if model.SubgraphsLength() < 1:
        raise ValueError(f"{path}: the model has no subgraph")
    g = model.Subgraphs(0)
    names = {v: k for k, v in vars(tfl.BuiltinOperator).items() if not k.startswith("_")}
    tensors = []
    for i in range(g.TensorsLength()):
        t = g.Tensors(i)
        dtype = TENSOR_TYPES.get(t.Type())
        shape = tuple(int(s) for s in t.ShapeAsNumpy()) if t.ShapeLength() else ()
        q = t.Quantization()
        scale = np.asarray(q.ScaleAsNumpy(), np.float32) if q is not None and q.ScaleLength() else np.zeros(0, np.float32)
        zp = (np.asarray(q.ZeroPointAsNumpy(), np.int64) if q is not None and q.ZeroPointLength()
              else np.zeros(0, np.int64))
        data = None
        b = model.Buffers(t.Buffer())
        raw = b.DataAsNumpy() if b is not None and b.DataLength() else None
        if raw is None and b is not None and b.Offset() > 1:  # large models keep buffers after the flatbuffer
            raw = np.frombuffer(buf, np.uint8, count=int(b.Size()), offset=int(b.Offset()))
        if raw is not None and not isinstance(raw, int):
            if dtype is None:
                raise ValueError(f"{path}: tensor {t.Name().decode()!r} has unsupported type {t.Type()}")
            data = np.frombuffer(np.asarray(raw, np.uint8).tobytes(), dtype=dtype).reshape(shape)
        tensors.append(Tensor(i, t.Name().decode(), shape, dtype, scale, zp,
                              int(q.QuantizedDimension()) if q is not None else 0, data))
    ops = []
    for k in range(g.OperatorsLength()):
        op = g.Operators(k)
        code = model.OperatorCodes(op.OpcodeIndex())
        kind = names.get(max(code.BuiltinCode(), code.DeprecatedBuiltinCode()), "CUSTOM")
        ops.append(Op(kind, tuple(int(i) for i in op.InputsAsNumpy()), tuple(int(i) for i in op.OutputsAsNumpy()),
                      _options(tfl, kind, op)))
    return Graph(tensors, ops, tuple(int(i) for i in g.InputsAsNumpy()), tuple(int(i) for i in g.OutputsAsNumpy()))


def dequantize(t: Tensor) -> np.ndarray:
    """A constant tensor as float32: ``s_c · (q − z_c)`` along ``quantized_dimension`` (module docstring)."""
    if t.data is None:
        raise ValueError(f"tensor {t.name!r} is not a constant")
    if t.dtype in (np.float32, np.float16):
        return t.data.astype(np.float32)
    if t.scale.size == 0:
        raise ValueError(f"tensor {t.name!r} is {np.dtype(t.dtype).name} without quantisation parameters")
    shape = [1] * t.data.ndim
    if t.scale.size > 1:
        if t.data.ndim == 0 or t.data.shape[t.quantized_dimension] != t.scale.size:
            raise ValueError(f"tensor {t.name!r}: {t.scale.size} scales for shape {t.shape} along axis "
                             f"{t.quantized_dimension}")
        shape[t.quantized_dimension] = t.scale.size
    zp = t.zero_point if t.zero_point.size else np.zeros(1, np.int64)
    scale = t.scale.astype(np.float64).reshape(shape if t.scale.size > 1 else [1] * t.data.ndim)
    zero = zp.astype(np.float64).reshape(shape if zp.size > 1 else [1] * t.data.ndim)
    return (scale * (t.data.astype(np.float64) - zero)).astype(np.float32)


def conv_weight_to_torch(w: np.ndarray) -> torch.Tensor:
    """TFLite ``CONV_2D`` kernel ``[O,H,W,I]`` → PyTorch ``Conv2d`` weight ``[O,I,H,W]``."""
    if w.ndim != 4:
        raise ValueError(f"a CONV_2D kernel is [O,H,W,I], got shape {w.shape}")
    return torch.from_numpy(np.ascontiguousarray(w.transpose(0, 3, 1, 2)))


def depthwise_weight_to_torch(w: np.ndarray) -> torch.Tensor:
    """TFLite ``DEPTHWISE_CONV_2D`` kernel ``[1,H,W,C]`` (multiplier 1) → PyTorch ``[C,1,H,W]`` (groups = C)."""
    if w.ndim != 4 or w.shape[0] != 1:
        raise ValueError(f"a DEPTHWISE_CONV_2D kernel is [1,H,W,C], got shape {w.shape}")
    return torch.from_numpy(np.ascontiguousarray(w.transpose(3, 0, 1, 2)))


def conv_ops(graph: Graph) -> list[Op]:
    return [op for op in graph.ops if op.kind in ("CONV_2D", "DEPTHWISE_CONV_2D")]


def _pad_of(graph: Graph, op: Op) -> tuple[int, int, int, int]:
    """Explicit ``(top, bottom, left, right)`` padding of a VALID conv's input (a ``PAD`` op, or none)."""
    src = graph.producer(op.inputs[0])
    if src is None or src.kind != "PAD":
        return 0, 0, 0, 0
    pads = graph.tensors[src.inputs[1]].data
    if pads is None or pads.shape != (4, 2) or pads[0].any() or pads[3].any():
        raise ValueError(f"PAD before {op.kind} pads batch/channels or is not constant: {pads}")
    return int(pads[1, 0]), int(pads[1, 1]), int(pads[2, 0]), int(pads[2, 1])


def check_conv(graph: Graph, op: Op, conv: nn.Conv2d, act: str, where: str) -> None:
    """Raise ``ValueError`` (naming ``where``) unless ``op`` computes what ``conv`` followed by ``act`` does."""
    depthwise = op.kind == "DEPTHWISE_CONV_2D"
    if depthwise != (conv.groups > 1):
        raise ValueError(f"{where}: the file has {op.kind}, the model a conv with groups={conv.groups}")
    o = op.options
    if depthwise and o.get("depth_multiplier", 1) != 1:
        raise ValueError(f"{where}: depth multiplier {o['depth_multiplier']} (only 1 is supported)")
    if o["dilation"] != (1, 1) or o["padding"] != "valid":
        raise ValueError(f"{where}: {op.kind} with padding {o['padding']!r}, dilation {o['dilation']} "
                         f"(the model has explicit symmetric padding, no dilation)")
    if tuple(o["stride"]) != tuple(conv.stride):
        raise ValueError(f"{where}: stride {o['stride']} in the file, {conv.stride} in the model")
    p = conv.padding[0] if isinstance(conv.padding, tuple) else conv.padding
    if _pad_of(graph, op) != (p, p, p, p):
        raise ValueError(f"{where}: the file pads {_pad_of(graph, op)}, the model {p} on every side")
    if o["activation"] != act:
        raise ValueError(f"{where}: fused activation {o['activation']!r} in the file, {act!r} in the model")


def fastdepth_widths(graph: Graph) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(encoder_channels, decoder_channels)`` of a FastDepth graph: the output widths of its pointwise convs
    (the stem's and the 13 encoder blocks', then the 5 decoder blocks')."""
    convs = conv_ops(graph)
    if len(convs) != 38:
        raise ValueError(f"FastDepth has 38 convolutions (stem, 18 depthwise-separable blocks, head); the file "
                         f"has {len(convs)}")
    widths = [graph.tensors[op.inputs[1]].shape[0] for op in convs if op.kind == "CONV_2D"]
    return tuple(widths[:14]), tuple(widths[14:19])


def fastdepth_from_tflite(path: str | os.PathLike) -> nn.Module:
    """The ``fastdepth_nyu`` model with the weights of the TFLite file ``path`` (checks: module docstring)."""
    from .fastdepth import SKIPS, VARIANTS, FastDepth
    from .registry import create_model

    graph = read_tflite(path)
    try:
        enc, dec = fastdepth_widths(graph)
        builder = {n: p.default for n, p in inspect.signature(FastDepth.__init__).parameters.items()}
        variant = {**builder, **VARIANTS["fastdepth_nyu"].defaults}
        widths = {"encoder_channels": enc, "decoder_channels": dec}
        inp, out = graph.tensors[graph.inputs[0]], graph.tensors[graph.outputs[0]]
        if len(inp.shape) != 4 or inp.shape[3] != 3:
            raise ValueError(f"input {inp.name!r} has shape {inp.shape}, expected [1,H,W,3] RGB")
        if inp.scale.size and not (math.isclose(float(inp.scale[0]), 1 / 255, rel_tol=1e-5)
                                   and int(inp.zero_point[0]) == 0):
            raise ValueError(f"input {inp.name!r} is quantised with scale {inp.scale[0]}, zero point "
                             f"{inp.zero_point[0]} (expected RGB 0..255 → [0, 1]: scale 1/255, zero point 0)")
        found: dict[str, Any] = {"input_size": tuple(inp.shape[1:3]), **widths}
        if out.scale.size:  # the largest value the quantised output can take
            found["max_depth"] = round(float(out.scale[0]) * (255 - int(out.zero_point[0])), 3)
        # only what differs from the variant's table goes into the options (and so into config.json)
        options = {k: list(v) if isinstance(v, tuple) else v for k, v in found.items()
                   if tuple(np.atleast_1d(variant[k])) != tuple(np.atleast_1d(v))}
        model = create_model("fastdepth_nyu", **options)
        modules = [m for m in model.modules() if isinstance(m, nn.Conv2d)]
        convs = conv_ops(graph)
        n_encoder = 1 + 2 * 13
        with torch.no_grad():
            for i, (op, conv) in enumerate(zip(convs, modules)):
                where = f"{Path(path).name}: conv {i} ({graph.tensors[op.outputs[0]].name})"
                check_conv(graph, op, conv, "relu6" if i < n_encoder else "relu", where)
                w = dequantize(graph.tensors[op.inputs[1]])
                weight = depthwise_weight_to_torch(w) if op.kind == "DEPTHWISE_CONV_2D" else conv_weight_to_torch(w)
                if tuple(weight.shape) != tuple(conv.weight.shape):
                    raise ValueError(f"{where}: kernel {tuple(weight.shape)} (as OIHW), model {tuple(conv.weight.shape)}")
                conv.weight.copy_(weight)
                conv.bias.copy_(torch.from_numpy(dequantize(graph.tensors[op.inputs[2]])))
        resizes = [op for op in graph.ops if op.kind == "RESIZE_NEAREST_NEIGHBOR"]
        if len(resizes) != 5 or any(op.options["align_corners"] or op.options["half_pixel_centers"] for op in resizes):
            raise ValueError(f"expected 5 RESIZE_NEAREST_NEIGHBOR with align_corners = half_pixel_centers = False, "
                             f"got {[op.options for op in resizes]}")
        _check_skips(graph, convs, SKIPS)
    except ValueError as err:
        raise ValueError(f"{path}: not the FastDepth graph rtdepth reads: {err}") from None
    model.eval()
    return model


def _check_skips(graph: Graph, convs: list[Op], skips: dict[int, int]) -> None:
    """Each ``ADD`` sums an upsampled decoder block and the output of the encoder layer :data:`SKIPS` names."""
    layer_out = {0: convs[0].outputs[0], **{i: convs[2 * i].outputs[0] for i in range(1, 14)}}
    adds = [op for op in graph.ops if op.kind == "ADD"]
    found = sorted((layer for op in adds for layer, t in layer_out.items() if t in op.inputs), reverse=True)
    if found != sorted(skips.values(), reverse=True) or any(op.options["activation"] != "none" for op in adds):
        raise ValueError(f"the ADD skips take encoder layers {found}, FastDepth's are {sorted(skips.values())}")


# --- the TFLite interpreter, for verification (``ai-edge-litert``, the ``tflite`` extra) ------------------------
def tflite_interpreter(path: str | os.PathLike, threads: int = 1, reference: bool = False,
                       keep_tensors: bool = False) -> Any:
    """An allocated LiteRT interpreter of ``path``: XNNPACK (the default delegate), or the reference kernels
    (``reference``); ``keep_tensors`` keeps every intermediate tensor readable after ``invoke``."""
    try:
        from ai_edge_litert.interpreter import Interpreter, OpResolverType
    except ImportError as err:
        raise ImportError("running .tflite files needs 'ai-edge-litert': pip install 'rtdepth[tflite]'") from err
    kind = OpResolverType.BUILTIN_REF if reference else OpResolverType.AUTO
    with warnings.catch_warnings():  # keep_tensors is for debugging, it warns: that is what it is used for here
        warnings.simplefilter("ignore", UserWarning)
        it = Interpreter(model_path=str(path), num_threads=threads, experimental_op_resolver_type=kind,
                         experimental_preserve_all_tensors=keep_tensors)
    it.allocate_tensors()
    return it


def tflite_predict(interpreter: Any, rgb: np.ndarray) -> np.ndarray:
    """Run a uint8-in/uint8-out depth file on ``rgb`` (``[H,W,3]`` uint8); the dequantised output ``[H,W]``."""
    i, o = interpreter.get_input_details()[0], interpreter.get_output_details()[0]
    interpreter.set_tensor(i["index"], np.ascontiguousarray(rgb, dtype=np.uint8)[None])
    interpreter.invoke()
    out = interpreter.get_tensor(o["index"])[0, ..., 0].astype(np.float32)
    scale, zero = o["quantization"]
    return (out - zero) * scale if scale else out


def conv_errors(graph: Graph, interpreter: Any, model: nn.Module) -> list[float]:
    """Per conv of the file, in output quantisation steps: the largest difference between the PyTorch conv
    (+ activation) applied to the interpreter's own dequantised input and the interpreter's dequantised
    output, after clamping the PyTorch value into the output's int8 range (which the file saturates).

    Call after ``tflite_predict`` on an interpreter made with ``keep_tensors``. Exact arithmetic gives ≤ 0.5
    (the output's rounding), so a wrong layout, pad or activation shows as many steps."""
    def value(index: int) -> np.ndarray:
        t = graph.tensors[index]
        q = interpreter.get_tensor(index).astype(np.float32)
        return (q - float(t.zero_point[0])) * float(t.scale[0]) if t.scale.size else q

    modules = [m for m in model.modules() if isinstance(m, nn.Conv2d)]
    errors = []
    for op, conv in zip(conv_ops(graph), modules):
        src = graph.producer(op.inputs[0])
        x = value(src.inputs[0] if src is not None and src.kind == "PAD" else op.inputs[0])
        with torch.no_grad():
            y = conv(torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))).numpy().transpose(0, 2, 3, 1)
        act = op.options["activation"]
        y = np.clip(y, 0.0, 6.0) if act == "relu6" else np.maximum(y, 0.0) if act == "relu" else y
        t = graph.tensors[op.outputs[0]]
        s, z = float(t.scale[0]), float(t.zero_point[0])
        lo, hi = (np.iinfo(t.dtype).min, np.iinfo(t.dtype).max) if t.dtype in (np.int8, np.uint8) else (-np.inf, np.inf)
        y = np.clip(y, (lo - z) * s, (hi - z) * s)
        errors.append(float(np.abs(y - value(op.outputs[0])).max() / s))
    return errors
