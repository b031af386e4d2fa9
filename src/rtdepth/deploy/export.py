"""ONNX export of a depth model, verified against PyTorch on real samples.

The exported graph takes raw RGB in [0, 1] as input ``image`` ``[B,3,H,W]`` (static shape, B = ``batch``)
and returns ``depth`` ``[B,1,h,w]`` — the model's ``forward``, normalisation included. The model's native
size, depth range and output kind travel in the file's ``metadata_props`` (``rtdepth.*``, see
:mod:`rtdepth.deploy.artifact`).

Verification runs ONNX Runtime (CPU, all graph optimisations, as :func:`~rtdepth.deploy.load_runtime` does)
and PyTorch (fp32) on the same samples — synthetic frames rendered with
:func:`rtdepth.data.synthetic.render_sequence`, or images from a dataset — and compares

    max_abs = max |d_onnx − d_torch|,   max_rel = max_abs / (max_depth − min_depth)

(for ``relative_inverse`` outputs, whose range is not fixed, the range is that of the PyTorch prediction).
The export passes when ``max_rel ≤ tol`` (default 1e-3: a millimetre per metre of depth range).
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import time
import warnings
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import torch
from torch import nn

from ..utils import atomic_path
from ..data.sample import image_tensor
from ..models.predict import resize_image
from .artifact import onnx_metadata

DEFAULT_TOL = 1e-3
DEFAULT_SAMPLES = 4
LEGACY_OPSET = 17
EXPORTERS = ("auto", "legacy", "dynamo")
#: the ONNX opsets each exporter writes: torch.onnx's TorchScript exporter up to 20 (rtdepth's nets need
#: ``Resize`` from opset 11), the dynamo exporter from 18; ``auto`` tries legacy first, so it takes legacy's
OPSETS = {"legacy": (11, 20), "auto": (11, 20), "dynamo": (18, 23)}
INPUT_NAME, OUTPUT_NAME = "image", "depth"


def check_opset(opset: int | None, exporter: str = "auto") -> None:
    """``ValueError`` unless ``opset`` (``None``: the exporter's default) is one ``exporter`` writes."""
    if opset is None:
        return
    lo, hi = OPSETS.get(exporter, OPSETS["auto"])
    if not lo <= int(opset) <= hi:
        raise ValueError(f"opset {opset} is not supported by the {exporter} exporter; choose {lo} to {hi}")


class ExportError(RuntimeError):
    """Export failed, or the exported graph disagrees with PyTorch beyond the tolerance (``.report``)."""

    def __init__(self, message: str, report: "ExportReport | None" = None) -> None:
        super().__init__(message)
        self.report = report


@dataclass
class Verification:
    """ONNX Runtime vs PyTorch on ``samples`` images (depth in the model's units)."""

    samples: int
    max_abs: float
    mean_abs: float
    max_rel: float
    depth_range: float
    tol: float
    passed: bool
    source: str  # where the samples came from

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class ExportReport:
    """What :func:`export_onnx` wrote and how it checked it."""

    path: Path
    model: str
    exporter: str
    opset: int
    input_size: tuple[int, int]
    output_size: tuple[int, int]
    batch: int
    seconds: float
    size_bytes: int
    verification: Verification | None
    notes: list[str] = field(default_factory=list)  # e.g. why the legacy exporter was not used

    @property
    def passed(self) -> bool:
        """True when verified within tolerance (or not verified)."""
        return self.verification is None or self.verification.passed

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["path"] = str(self.path)
        d["input_size"] = list(self.input_size)
        d["output_size"] = list(self.output_size)
        d["verification"] = None if self.verification is None else self.verification.to_dict()
        return d


# --- samples -------------------------------------------------------------------------------------------------
def verification_samples(size: tuple[int, int], n: int = DEFAULT_SAMPLES, data: Any = None, *,
                         scene: str | None = None, max_depth: float | None = None, seed: int = 0
                         ) -> tuple[list[torch.Tensor], str]:
    """``n`` RGB images ``[3,H,W]`` in [0, 1] at ``size = (H, W)`` and a description of their source.

    ``data``: ``None`` renders synthetic frames (``indoor`` when ``max_depth ≤ 10`` m, else ``outdoor``, unless
    ``scene`` is given); a ``"KIND:ROOT"`` string or a dataset (items with ``"image"``) reads its first ``n``
    items, resized bilinearly to ``size``.
    """
    if n < 1:
        raise ValueError(f"need at least one verification sample, got n={n}")
    H, W = size
    if data is None:
        from ..data.synthetic import render_sequence

        scene = scene or ("indoor" if max_depth is None or max_depth <= 10.0 else "outdoor")
        imgs = [image_tensor(f.rgb) for f in render_sequence(scene, frames=n, size=(H, W), seed=seed)]
        return imgs, f"synthetic:{scene} seed {seed}, {n} frames"
    source = "dataset"
    if isinstance(data, (str, os.PathLike)):
        from ..data.readers import load_dataset, parse_data_spec

        source = str(data)
        kind, root = parse_data_spec(str(data))
        data = load_dataset(kind, root)
    if len(data) == 0:
        raise ValueError(f"{source}: the verification dataset is empty")
    imgs = []
    for i in range(min(n, len(data))):
        img = data[i]["image"]
        if not isinstance(img, torch.Tensor) or img.ndim != 3 or img.shape[0] != 3:
            raise ValueError(f"{source}: item {i} 'image' must be a [3,H,W] tensor")
        imgs.append(resize_image(img[None].float(), (H, W))[0])
    return imgs, f"{source}, {len(imgs)} items"


# --- export --------------------------------------------------------------------------------------------------
@contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence the exporters' deprecation/tracer warnings and the 'torchvision is not installed' log lines."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch.onnx._internal.exporter._registration",
                                              "onnxscript", "torch._dynamo", "torch.export")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for lg, lvl in zip(loggers, levels):
            lg.setLevel(lvl)


class ExportInputError(ExportError, ValueError):
    """The model cannot run at the requested input size (bad usage, not a failed export)."""


def _export_legacy(model: nn.Module, x: torch.Tensor, path: Path, opset: int | None) -> int:
    opset = opset or LEGACY_OPSET
    torch.onnx.export(model, (x,), str(path), dynamo=False, input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
                      opset_version=opset, do_constant_folding=True)
    return opset


def _export_dynamo(model: nn.Module, x: torch.Tensor, path: Path, opset: int | None) -> int:
    kwargs: dict[str, Any] = {"opset_version": opset} if opset else {}
    with contextlib.redirect_stdout(io.StringIO()):  # the exporter prints its progress
        program = torch.onnx.export(model, (x,), None, dynamo=True, input_names=[INPUT_NAME],
                                    output_names=[OUTPUT_NAME], optimize=True, verify=False, **kwargs)
    program.save(str(path), external_data=False)
    return int(opset) if opset else -1


def _declare_output_shape(proto: Any, shape: tuple[int, ...]) -> None:
    """Write the static output shape into the graph (the legacy exporter leaves it symbolic after ``Pad``)."""
    out = proto.graph.output[0].type.tensor_type
    dims = out.shape.dim
    if len(dims) != len(shape):
        del dims[:]
        for _ in shape:
            dims.add()
    for d, v in zip(dims, shape):
        d.ClearField("dim_param")
        d.dim_value = int(v)


def export_onnx(
    model: Any,
    path: str | os.PathLike,
    size: tuple[int, int] | None = None,
    opset: int | None = None,
    verify: bool = True,
    samples: Sequence[torch.Tensor] | Any = None,
    *,
    tol: float = DEFAULT_TOL,
    batch: int = 1,
    exporter: str = "auto",
    source_model: str | os.PathLike | None = None,
    num_samples: int = DEFAULT_SAMPLES,
) -> ExportReport:
    """Export ``model`` (a ``DepthModel`` or a model folder) to ONNX at ``path`` and verify it.

    ``size = (H, W)`` is the static input size (default: the model's native ``input_size``); ``batch`` the
    static batch. ``exporter``: ``"legacy"`` (TorchScript tracing), ``"dynamo"`` (``torch.export``), or
    ``"auto"`` (legacy, falling back to dynamo where tracing fails — e.g. transformers' ``round(tensor)``; the
    legacy exporter is tried first because it exports SPEED-sized models several times faster and ONNX Runtime
    runs both graphs at the same speed; ``report.notes`` says why a fallback happened). ``samples``: a list of ``[3,H,W]`` images,
    a dataset, a ``"KIND:ROOT"`` spec, or ``None`` for ``num_samples`` rendered synthetic frames.
    Raises :class:`ExportError` when the export fails or verification exceeds ``tol`` (the file is kept,
    and the error's ``.report`` says by how much).
    """
    import onnx

    from ..models import load_model

    if exporter not in EXPORTERS:
        raise ValueError(f"exporter must be one of {list(EXPORTERS)}, got {exporter!r}")
    if batch < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if not math.isfinite(tol) or tol <= 0:
        raise ValueError(f"tol must be a finite number > 0, got {tol}")
    check_opset(opset, exporter)
    if isinstance(model, (str, os.PathLike)):
        source_model = source_model if source_model is not None else str(model)
        model = load_model(model)
    if not isinstance(model, nn.Module) or not hasattr(model, "input_size"):
        raise TypeError(f"model must be a DepthModel or a model folder, got {type(model).__name__}")
    size = tuple(int(v) for v in (size or model.input_size))  # type: ignore[assignment]
    if len(size) != 2 or min(size) <= 0:
        raise ValueError(f"size must be (H, W) with positive sides, got {size}")
    path = Path(path)
    if path.suffix.lower() != ".onnx":
        raise ValueError(f"{path}: the output file must end in .onnx")
    model = model.float().eval()
    x = torch.rand(batch, 3, *size)
    try:
        with torch.no_grad():
            out_size = tuple(int(v) for v in model(x).shape[-2:])
    except Exception as err:  # the model's own input checks (e.g. sizes divisible by 32) or shape errors
        raise ExportInputError(f"cannot export {getattr(model, 'model_name', type(model).__name__)} at "
                          f"{size[1]}x{size[0]}: the PyTorch forward fails ({type(err).__name__}: {err})") from err
    t0 = time.perf_counter()
    used, errors = None, []
    with atomic_path(path) as tmp, torch.no_grad(), _quiet_exporter():
        order = ["legacy", "dynamo"] if exporter == "auto" else [exporter]
        for name in order:
            try:
                got_opset = (_export_legacy if name == "legacy" else _export_dynamo)(model, x, tmp, opset)
                used = name
                break
            except Exception as err:  # both exporters raise many error types; keep each message
                errors.append(f"{name}: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}")
        if used is None:
            raise ExportError(f"cannot export {getattr(model, 'model_name', type(model).__name__)} at "
                              f"{size[1]}x{size[0]} to ONNX: " + "; ".join(errors))
        proto = onnx.load(str(tmp))
        # the opset the file declares (an exporter may write another than the one asked for)
        got_opset = next((o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")), got_opset)
        # the model's own native size is what it was trained at; the artifact's input size is the export size
        meta = onnx_metadata(model, source_model=None if source_model is None else str(source_model))
        meta["rtdepth.input_size"] = f"[{size[0]}, {size[1]}]"
        meta["rtdepth.exporter"] = used
        del proto.metadata_props[:]
        for k, v in meta.items():
            proto.metadata_props.add(key=k, value=v)
        proto.producer_name = "rtdepth"
        _declare_output_shape(proto, (batch, 1, *out_size))
        onnx.save(proto, str(tmp))
    seconds = time.perf_counter() - t0
    report = ExportReport(path=path, model=getattr(model, "model_name", type(model).__name__), exporter=used,
                          opset=int(got_opset), input_size=size, output_size=out_size, batch=batch,
                          seconds=seconds, size_bytes=path.stat().st_size, verification=None, notes=errors)
    if verify:
        report.verification = verify_onnx(path, model, samples, tol=tol, num_samples=num_samples)
        if not report.verification.passed:
            v = report.verification
            raise ExportError(f"{path}: ONNX Runtime disagrees with PyTorch on {v.samples} samples ({v.source}): "
                              f"max abs error {v.max_abs:.3g} = {v.max_rel:.3g} of the depth range {v.depth_range:.3g}"
                              f" > tol {v.tol:g} (the file is kept for inspection)", report)
    return report


def verify_onnx(path: str | os.PathLike, model: nn.Module, samples: Any = None, *, tol: float = DEFAULT_TOL,
                num_samples: int = DEFAULT_SAMPLES) -> Verification:
    """Run the ONNX file at ``path`` (ONNX Runtime, CPU) and ``model`` (PyTorch fp32) on the same samples at
    the file's input size and compare them (see the module docstring for the error measures)."""
    import onnxruntime as ort

    path = Path(path)
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads = torch.get_num_threads()
    so.log_severity_level = 3
    try:
        sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own exception types
        raise ExportError(f"{path}: ONNX Runtime cannot load the exported model ({err})") from err
    shape = sess.get_inputs()[0].shape
    if len(shape) != 4 or not all(isinstance(s, int) for s in shape):
        raise ExportError(f"{path}: input {sess.get_inputs()[0].name!r} must have a static [B,3,H,W] shape, got {shape}")
    batch, H, W = int(shape[0]), int(shape[2]), int(shape[3])
    if samples is None or not isinstance(samples, (list, tuple)):
        imgs, source = verification_samples((H, W), num_samples, samples, max_depth=float(model.max_depth))
    else:
        imgs, source = list(samples), "given samples"
    if not imgs:
        raise ValueError("verification needs at least one sample image")
    for i, img in enumerate(imgs):
        if not isinstance(img, torch.Tensor) or img.ndim != 3 or img.shape[0] != 3:
            raise ValueError(f"verification sample {i} must be a [3,H,W] tensor, got "
                             f"{tuple(img.shape) if isinstance(img, torch.Tensor) else type(img).__name__}")
    xs = torch.stack([resize_image(im[None].float(), (H, W))[0] for im in imgs])
    # pad to a multiple of the static batch by repeating the last image
    n = xs.shape[0]
    if n % batch:
        xs = torch.cat([xs, xs[-1:].expand(batch - n % batch, -1, -1, -1)])
    model = model.float().eval()
    max_abs = 0.0
    abs_sum, count = 0.0, 0
    lo, hi = float("inf"), float("-inf")
    in_name = sess.get_inputs()[0].name
    with torch.no_grad():
        for b in range(0, xs.shape[0], batch):
            xb = xs[b:b + batch]
            ref = model(xb).float().numpy()
            out = sess.run(None, {in_name: xb.numpy()})[0]
            if out.shape != ref.shape:
                raise ExportError(f"{path}: ONNX output shape {out.shape} differs from PyTorch's {ref.shape}")
            err = np.abs(out.astype(np.float64) - ref.astype(np.float64))
            if not np.isfinite(out).all():
                max_abs = float("inf")
            else:
                max_abs = max(max_abs, float(err.max()))
            abs_sum += float(err.sum())
            count += err.size
            lo, hi = min(lo, float(ref.min())), max(hi, float(ref.max()))
    if getattr(model, "output_kind", "metric") == "metric":
        rng = float(model.max_depth - model.min_depth)
    else:
        rng = max(hi - lo, 1e-12)
    max_rel = max_abs / rng
    return Verification(samples=n, max_abs=max_abs, mean_abs=abs_sum / max(count, 1), max_rel=max_rel,
                        depth_range=rng, tol=float(tol), passed=bool(max_rel <= tol), source=source)
