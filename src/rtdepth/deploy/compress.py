"""``compress``: turn a trained depth model into a compressed artifact by a scheme such as ``prune:0.1+fp16``.

A scheme is steps joined by ``+``, applied left to right (:func:`parse_scheme`):

=============  ==============================================================================================
``fp32``       no compression: the float32 ONNX export (the RMS paper's FP32 baseline)
``fp16``       half-precision weights (ONNX, or PyTorch safetensors with ``format="torch"``)
``int8[:M]``   ONNX Runtime static INT8 (QDQ, per-channel weights), calibrated with method M = percentile
               (default), minmax or entropy on real samples (:mod:`rtdepth.deploy.quantize`)
``prune:R``    the RMS paper's magnitude pruning to sparsity R ∈ (0, 1), gradual, optional fine-tuning
``sprune:R``   structured channel pruning of the fraction R of the channels (torch-pruning)
=============  ==============================================================================================

Pruning steps act on the PyTorch model, so they come first; then at most one precision step (``fp32``,
``fp16`` or ``int8``); each kind appears once. The artifact is a folder (:mod:`rtdepth.deploy.artifact`):
``artifact.json`` + ``model.onnx`` (default) or ``model/`` (a PyTorch model folder, ``format="torch"``, not for
``int8`` or ``sprune``); schemes with ``prune`` add ``weights.sparse.safetensors`` (the pruned weights stored as
bit mask + non-zeros, :mod:`rtdepth.deploy.sparse`: the true compressed size; rebuild the model with
:func:`rtdepth.deploy.prune.load_sparse_model`); schemes with ``sprune`` add ``pruned_torch/`` (the pruned
PyTorch model with its channel plan, :func:`rtdepth.deploy.prune.load_pruned_model`). ``artifact.json``
records the scheme, source model, calibration set and the report: REL (abs_rel) before and after on the
evaluation set, sizes, parameters, MACs, sparsity, and what each step did.
"""

from __future__ import annotations

import copy
import math
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import torch

from ..models import count_macs, count_parameters
from ..models.base import DepthModel

STEP_KINDS = ("fp32", "fp16", "int8", "prune", "sprune")
MODEL_STEPS = ("prune", "sprune")
PRECISION_STEPS = ("fp32", "fp16", "int8")
FORMATS = ("onnx", "torch")
SPARSE_NAME = "weights.sparse.safetensors"
PRUNED_TORCH_NAME = "pruned_torch"
CALIB_SEED, EVAL_SEED = 2000, 1000  # synthetic scenes disjoint from the training sets (seed 0)
DEFAULT_SYNTH = (4, 8)  # sequences, frames of a rendered synthetic calibration / evaluation set
#: gradual steps when fine-tuning between them (without fine-tuning, gradual magnitude pruning ends exactly
#: where one step does, so one step is the default then)
DEFAULT_PRUNE_STEPS = {"prune": 10, "sprune": 5}


class SchemeError(ValueError):
    """A compression scheme string is malformed; the message names the scheme and the bad step."""


@dataclass(frozen=True)
class Step:
    """One step of a scheme: ``kind`` (:data:`STEP_KINDS`), its ``ratio`` (prune, sprune) or calibration
    ``method`` (int8)."""

    kind: str
    ratio: float | None = None
    method: str | None = None

    def __str__(self) -> str:
        if self.ratio is not None:
            return f"{self.kind}:{self.ratio:g}"
        if self.method is not None:
            return f"{self.kind}:{self.method}"
        return self.kind


def _ratio(text: str, scheme: str, part: str) -> float:
    try:
        r = float(text)
    except ValueError:
        raise SchemeError(f"scheme {scheme!r}: step {part!r}: ratio {text!r} is not a number (e.g. prune:0.1)") \
            from None
    if not 0.0 < r < 1.0 or math.isnan(r):
        raise SchemeError(f"scheme {scheme!r}: step {part!r}: ratio must lie strictly between 0 and 1, got {text}")
    return r


def parse_scheme(text: str) -> list[Step]:
    """Parse ``"prune:0.1+fp16"`` into ``[Step("prune", 0.1), Step("fp16")]`` (see the module docstring).

    Raises :class:`SchemeError` naming the scheme and the step that is wrong: unknown step, missing or bad
    ratio, an argument where none is allowed, a repeated step, two precision steps, or a pruning step after a
    precision step.
    """
    from .quantize import CALIBRATION_METHODS

    if not isinstance(text, str):
        raise SchemeError(f"a scheme must be a string such as 'prune:0.1+fp16', got {type(text).__name__}")
    scheme = text.strip()
    if not scheme:
        raise SchemeError("empty scheme; use e.g. fp16, int8, prune:0.1, sprune:0.3 or prune:0.1+fp16")
    steps: list[Step] = []
    for raw in scheme.split("+"):
        part = raw.strip().lower()
        if not part:
            raise SchemeError(f"scheme {scheme!r}: empty step (two '+' in a row, or a '+' at an end)")
        name, sep, arg = part.partition(":")
        name, arg = name.strip(), arg.strip()
        if name not in STEP_KINDS:
            raise SchemeError(f"scheme {scheme!r}: unknown step {part!r}; steps are fp32, fp16, int8[:minmax|"
                              f"entropy|percentile], prune:R and sprune:R")
        if name in MODEL_STEPS:
            if not sep or not arg:
                raise SchemeError(f"scheme {scheme!r}: step {part!r} needs a ratio, e.g. {name}:0.1")
            step = Step(name, ratio=_ratio(arg, scheme, part))
        elif name == "int8":
            if sep and arg not in CALIBRATION_METHODS:
                raise SchemeError(f"scheme {scheme!r}: step {part!r}: calibration method must be one of "
                                  f"{list(CALIBRATION_METHODS)}, got {arg!r}")
            step = Step(name, method=arg if sep else None)
        else:
            if sep:
                raise SchemeError(f"scheme {scheme!r}: step {part!r}: {name} takes no argument")
            step = Step(name)
        if any(s.kind == step.kind for s in steps):
            raise SchemeError(f"scheme {scheme!r}: step {step.kind!r} appears more than once")
        if step.kind in PRECISION_STEPS and any(s.kind in PRECISION_STEPS for s in steps):
            other = next(s for s in steps if s.kind in PRECISION_STEPS)
            raise SchemeError(f"scheme {scheme!r}: {other} and {step} are both precision steps; choose one")
        if step.kind in MODEL_STEPS and any(s.kind in PRECISION_STEPS for s in steps):
            raise SchemeError(f"scheme {scheme!r}: {step} comes after a precision step; pruning acts on the "
                              f"float PyTorch model, so write it first (e.g. {step}+fp16)")
        steps.append(step)
    return steps


def format_scheme(steps: Sequence[Step]) -> str:
    """The canonical text of ``steps`` (``parse_scheme(format_scheme(s)) == s``)."""
    return "+".join(str(s) for s in steps)


# --- data ---------------------------------------------------------------------------------------------------
@dataclass
class Finetune:
    """Fine-tuning between pruning steps: ``epochs`` passes over ``data`` (a ``"KIND:ROOT"`` spec or a dataset
    of contract samples; ``split`` for a spec) with Adam at ``lr``, batch ``batch_size``, loss ``loss``."""

    data: Any
    epochs: float = 1.0
    lr: float = 1e-4
    batch_size: int = 4
    loss: str = "sig"
    split: str | None = None

    def __post_init__(self) -> None:
        if not self.epochs >= 0:
            raise ValueError(f"fine-tuning epochs must be >= 0, got {self.epochs}")


def _open_data(data: Any, split: str | None, what: str) -> tuple[Any, str]:
    """``(dataset, description)`` from a ``"KIND:ROOT"`` spec or a dataset."""
    if isinstance(data, (str, os.PathLike)):
        from ..data.readers import load_dataset, parse_data_spec

        kind, root = parse_data_spec(str(data))
        try:
            ds = load_dataset(kind, root, split=split)
        except (FileNotFoundError, ValueError, KeyError) as err:
            raise ValueError(f"{what} data {data!r}: {err}") from err
        desc = f"{kind}:{root}" + (f" [{split}]" if split else "")
    else:
        if not hasattr(data, "__len__") or not hasattr(data, "__getitem__"):
            raise TypeError(f"{what} data must be a 'KIND:ROOT' spec or a dataset, got {type(data).__name__}")
        ds, desc = data, f"{type(data).__name__} ({len(data)} samples)"
    if len(ds) == 0:
        raise ValueError(f"{what} data {desc}: the dataset is empty")
    return ds, desc


def _scene_for(model: DepthModel) -> str:
    return "indoor" if float(model.max_depth) <= 10.0 else "outdoor"


def render_synthetic(model: DepthModel, seed: int, sequences: int = DEFAULT_SYNTH[0],
                     frames: int = DEFAULT_SYNTH[1]) -> tuple[list[dict[str, Any]], str]:
    """A freshly rendered synthetic set at the model's input size (indoor for max_depth ≤ 10 m, else outdoor),
    read into memory: ``(samples, description)``."""
    from ..data import load_dataset
    from ..data.synthetic import render_dataset

    scene = _scene_for(model)
    H, W = model.input_size
    with tempfile.TemporaryDirectory(prefix="rtdepth-synth-") as tmp:
        root = Path(tmp) / "synth"
        render_dataset(root, scene=scene, sequences=sequences, frames=frames, size=(H, W), seed=seed,
                       split="test", progress=False)
        ds = load_dataset("folder", str(root))
        samples = [ds[i] for i in range(len(ds))]
    return samples, f"synthetic:{scene} seed={seed} {sequences}x{frames} frames {W}x{H}"


# --- the report ---------------------------------------------------------------------------------------------
@dataclass
class CompressReport:
    """What :func:`compress` wrote and measured (also stored in ``artifact.json``).

    ``deviation`` is the artifact's disagreement with the source model on the evaluation images,
    mean |d_artifact − d_source| / d_source over all output pixels: REL can move either way under compression
    (a systematic shift may even lower it), the deviation says how far the compressed model is from the original.
    """

    scheme: str
    out: Path
    format: str
    precision: str
    source_model: str | None
    calibration: dict[str, Any] | None
    eval_data: str
    rel_before: float
    rel_after: float
    deviation: float
    metrics_before: dict[str, float]
    metrics_after: dict[str, float]
    size_before_bytes: int
    size_bytes: int
    sparse_size_bytes: int | None
    params_before: int
    params_after: int
    nonzero_params_after: int
    macs_before: int
    macs_after: int
    sparsity: float | None
    steps: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def rel_change(self) -> float:
        """(REL after − REL before) / REL before."""
        return (self.rel_after - self.rel_before) / self.rel_before if self.rel_before else float("nan")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["out"] = str(self.out)
        d["rel_change"] = self.rel_change
        return d

    def extra(self) -> dict[str, Any]:
        """The fields stored in ``artifact.json`` besides the standard ones."""
        d = self.to_dict()
        for k in ("scheme", "out", "format", "precision", "source_model", "calibration"):
            d.pop(k)
        return d


# --- helpers ------------------------------------------------------------------------------------------------
_METRIC_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "silog", "mae", "d1", "d2", "d3")


def _evaluate(model: Any, dataset: Any, progress: bool, what: str) -> dict[str, float]:
    from ..engine import evaluate

    res = evaluate(model, dataset, protocol="none", batch_size=4, progress=progress, description=what)
    return {k: float(res[k]) for k in _METRIC_KEYS if k in res}


@torch.no_grad()
def _deviation(source: Any, artifact: Any, dataset: Any) -> float:
    """mean |d_artifact − d_source| / d_source over the native-size predictions of every evaluation image."""
    from ..engine import infer_images

    total, count = 0.0, 0
    for i in range(0, len(dataset), 4):
        imgs = [dataset[j]["image"] for j in range(i, min(i + 4, len(dataset)))]
        a, b = infer_images(source, imgs), infer_images(artifact, imgs)
        for x, y in zip(a, b):
            total += float(((y - x).abs() / x.clamp_min(1e-6)).sum())
            count += x.numel()
    return total / max(count, 1)


def _state_bytes(model: torch.nn.Module) -> int:
    return sum(t.numel() * t.element_size() for t in model.state_dict().values())


def _folder_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _load_source(model_or_path: Any) -> tuple[DepthModel, str | None, int]:
    """``(a private copy of the model, its source description, its size on disk or in fp32 memory)``."""
    if isinstance(model_or_path, DepthModel):
        model = copy.deepcopy(model_or_path).float().eval()
        return model, getattr(model_or_path, "model_name", type(model_or_path).__name__), _state_bytes(model)
    if isinstance(model_or_path, torch.nn.Module):
        raise TypeError(f"compress needs a DepthModel (an rtdepth model), got {type(model_or_path).__name__}")
    from ..engine import load_any
    from ..models.base import CONFIG_NAME, WEIGHTS_NAME

    path = Path(os.fspath(model_or_path))
    net = load_any(path)
    if not isinstance(net, DepthModel):
        raise ValueError(f"{path}: compress needs a PyTorch model folder (or a training run folder), not an "
                         f"{type(net).__name__}; compress the model the artifact was made from")
    folder = path if (path / CONFIG_NAME).is_file() else path / "model"
    size = sum((folder / n).stat().st_size for n in (CONFIG_NAME, WEIGHTS_NAME) if (folder / n).is_file())
    return net.float().eval(), str(path), size


def _default_steps(kind: str, finetune: Any) -> int:
    return DEFAULT_PRUNE_STEPS[kind] if finetune is not None and finetune.steps > 0 else 1


def _prepare_out(out: Path, overwrite: bool) -> None:
    from .artifact import ARTIFACT_NAME

    owned = [ARTIFACT_NAME, "model.onnx", "model", SPARSE_NAME, PRUNED_TORCH_NAME]
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise FileExistsError(f"{out}: not empty; choose another folder or pass overwrite=True (--overwrite)")
        for name in owned:
            p = out / name
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    out.mkdir(parents=True, exist_ok=True)


def _write_onnx(model: DepthModel, file: Path, step: Step, scheme: str, source: str | None, eval_set: Any,
                details: dict[str, Any], *, calib: Any, calib_split: str | None, calib_samples: int,
                exclude: str | Sequence[str], activation_type: str) -> dict[str, Any] | None:
    """Export ``model`` (verified on evaluation images), apply the precision ``step`` and write ``file`` with
    the ``rtdepth.*`` metadata; returns the calibration record (INT8) or ``None``."""
    from .artifact import onnx_metadata
    from .export import export_onnx
    from .quantize import (DEFAULT_METHOD, calibration_images, convert_fp16, load_onnx, quantize_int8, save_onnx,
                           set_metadata)

    calibration = None
    verify_imgs = [eval_set[i]["image"] for i in range(min(4, len(eval_set)))]
    with tempfile.TemporaryDirectory(prefix="rtdepth-compress-") as tmp:
        fp32 = Path(tmp) / "fp32.onnx"
        exp = export_onnx(model, fp32, verify=True, samples=verify_imgs, source_model=source)
        details["export"] = {"exporter": exp.exporter, "opset": exp.opset, "fp32_bytes": exp.size_bytes,
                             "max_rel_error": exp.verification.max_rel if exp.verification else None}
        if step.kind == "fp16":
            convert_fp16(fp32, file)
        elif step.kind == "int8":
            if calib is None:
                cal_set, cal_desc = render_synthetic(model, CALIB_SEED)
            else:
                cal_set, cal_desc = _open_data(calib, calib_split, "calibration")
            images, names = calibration_images(cal_set, tuple(model.input_size), calib_samples)
            method = step.method or DEFAULT_METHOD
            q = quantize_int8(fp32, file, images, method=method, activation_type=activation_type, exclude=exclude)
            calibration = {"data": cal_desc, "samples": len(names), "method": method,
                           "activation_type": q.activation_type, "weight_type": q.weight_type,
                           "per_channel": q.per_channel, "nodes_excluded": q.nodes_excluded,
                           "names": names[:8] + (["…"] if len(names) > 8 else [])}
            details["int8"] = {"ops_after": q.ops_after}
        else:
            shutil.copyfile(fp32, file)
    proto = load_onnx(file)
    precision = "fp32" if step.kind == "fp32" else step.kind
    set_metadata(proto, onnx_metadata(model, source_model=source, precision=precision, scheme=scheme))
    save_onnx(proto, file)
    return calibration


# --- compress -----------------------------------------------------------------------------------------------
def compress(
    model_or_path: Any,
    scheme: str | Sequence[Step],
    out: str | os.PathLike,
    calib: Any = None,
    finetune: Finetune | Any = None,
    eval_data: Any = None,
    *,
    format: str | None = None,
    calib_samples: int = 32,
    calib_split: str | None = None,
    eval_split: str | None = None,
    prune_scope: str = "layer",
    prune_steps: int | None = None,
    exclude: str | Sequence[str] = "head",
    activation_type: str = "quint8",
    importance: str = "balanced",
    round_to: int | None = 16,
    overwrite: bool = False,
    progress: bool = False,
) -> CompressReport:
    """Compress ``model_or_path`` (a ``DepthModel``, model folder or run folder) by ``scheme`` into the artifact
    folder ``out`` and measure REL before and after.

    ``calib``: INT8 calibration data (``"KIND:ROOT"`` or a dataset; ``None`` renders a synthetic set);
    ``calib_samples`` images are used, evenly spaced over it. ``finetune``: a :class:`Finetune` (or data, for
    one epoch) to fine-tune between pruning steps. ``eval_data``: where REL is measured (``None`` renders a
    fresh synthetic test set). ``format``: ``"onnx"`` (default) or ``"torch"``. ``prune_scope``: ``"layer"``
    or ``"global"`` magnitude ranking; ``prune_steps``: gradual steps (default with fine-tuning 10 for prune,
    5 for sprune; without, 1).
    ``exclude``: INT8 nodes kept in float (``"head"``, ``"none"`` or node names); ``activation_type``:
    ``"quint8"`` or ``"qint8"``; ``importance``: structured-pruning importance (``"balanced"``/``"magnitude"``);
    ``round_to``: structured pruning keeps channel counts that are multiples of this (default 16, the floats in
    an AVX-512 register, which ONNX Runtime's NCHWc kernels block by: SPEED ``sprune:0.3`` at 192×256 runs in
    12.4 ms with it and 14.7 ms without, the unpruned model 13.8 ms; ``None`` prunes exactly ``R``).
    """
    from . import prune as P
    from .artifact import write_artifact

    t0 = time.perf_counter()
    steps = parse_scheme(scheme) if isinstance(scheme, str) else list(scheme)
    if not steps or not all(isinstance(s, Step) for s in steps):
        raise SchemeError(f"scheme must be a string or a non-empty list of Step, got {scheme!r}")
    text = format_scheme(steps)
    kinds = {s.kind: s for s in steps}
    fmt = format or "onnx"
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {list(FORMATS)}, got {fmt!r}")
    if fmt == "torch" and "int8" in kinds:
        raise ValueError(f"scheme {text!r}: format 'torch' is not possible (INT8 runs in ONNX Runtime)")
    if fmt == "torch" and "sprune" in kinds:
        raise ValueError(f"scheme {text!r}: format 'torch' is not possible (a channel-pruned model no longer fits "
                         f"its registry config; its PyTorch form is written to {PRUNED_TORCH_NAME}/ beside the ONNX "
                         f"artifact)")
    if prune_steps is not None and (int(prune_steps) != prune_steps or prune_steps < 1):
        raise ValueError(f"prune_steps must be a positive integer, got {prune_steps!r}")
    if calib_samples < 1:
        raise ValueError(f"calib_samples must be >= 1, got {calib_samples}")
    out = Path(out)

    model, source, size_before = _load_source(model_or_path)
    _prepare_out(out, overwrite)

    # --- data: evaluation, fine-tuning, calibration --------------------------------------------------------
    if eval_data is None:
        eval_set, eval_desc = render_synthetic(model, EVAL_SEED)
    else:
        eval_set, eval_desc = _open_data(eval_data, eval_split, "evaluation")
    ft_spec = None
    if finetune is not None and any(s.kind in MODEL_STEPS for s in steps):
        ft = finetune if isinstance(finetune, Finetune) else Finetune(data=finetune)
        ft_set, ft_desc = _open_data(ft.data, ft.split, "fine-tuning")
        n_steps = math.ceil(ft.epochs * len(ft_set) / min(ft.batch_size, len(ft_set)))
        ft_spec = P.FinetuneSpec(dataset=ft_set, steps=n_steps, lr=ft.lr, batch_size=ft.batch_size,
                                 loss=ft.loss, describe=ft_desc)

    metrics_before = _evaluate(model, eval_set, progress, "eval (before)")
    original = copy.deepcopy(model)  # the uncompressed model, to measure the deviation
    params_before = count_parameters(model)
    macs_before = count_macs(model, tuple(model.input_size))
    details: dict[str, Any] = {}
    if ft_spec is not None:
        details["finetune"] = {"data": ft_spec.describe, "steps": ft_spec.steps, "lr": ft_spec.lr,
                               "batch_size": ft_spec.batch_size, "loss": ft_spec.loss}

    # --- model steps -------------------------------------------------------------------------------------
    prune_result = None
    for step in steps:
        if step.kind == "sprune":
            res = P.structured_prune(model, step.ratio, steps=prune_steps or _default_steps("sprune", ft_spec),
                                     finetune=ft_spec, importance=importance, round_to=round_to, progress=progress)
            details["sprune"] = res.to_dict()
        elif step.kind == "prune":
            prune_result = P.magnitude_prune(model, step.ratio, scope=prune_scope,
                                             steps=prune_steps or _default_steps("prune", ft_spec), finetune=ft_spec,
                                             progress=progress)
            details["prune"] = prune_result.to_dict()
    model.eval()
    precision_step = next((s for s in steps if s.kind in PRECISION_STEPS), Step("fp32"))
    precision = "fp32" if precision_step.kind == "fp32" else precision_step.kind

    sparse_bytes = None
    if "sprune" in kinds:
        P.save_pruned_model(model, out / PRUNED_TORCH_NAME)
    if prune_result is not None:
        info = P.save_sparse_model(model, out / SPARSE_NAME, dtype=torch.float16 if precision == "fp16" else None)
        sparse_bytes = info["file_bytes"]
        details["sparse_file"] = {"file": SPARSE_NAME, **info}
    nonzero = sum(int(torch.count_nonzero(p)) for p in model.parameters())
    params_after = count_parameters(model)
    macs_after = count_macs(model, tuple(model.input_size))

    # --- precision steps / writing -----------------------------------------------------------------------
    calibration = None
    if fmt == "torch":
        file = out / "model"
        (copy.deepcopy(model).half() if precision == "fp16" else model).save_pretrained(file)
    else:
        file = out / "model.onnx"
        calibration = _write_onnx(model, file, precision_step, text, source, eval_set, details, calib=calib,
                                  calib_split=calib_split, calib_samples=calib_samples, exclude=exclude,
                                  activation_type=activation_type)

    # --- after: evaluate the artifact as a runtime loads it ---------------------------------------------------
    from .runtime import load_runtime

    runtime = load_runtime(file)
    metrics_after = _evaluate(runtime, eval_set, progress, "eval (after)")
    deviation = _deviation(original, runtime, eval_set)
    size_bytes = _folder_bytes(file) if fmt == "torch" else file.stat().st_size
    report = CompressReport(
        scheme=text, out=out, format=fmt, precision=precision, source_model=source, calibration=calibration,
        eval_data=eval_desc, rel_before=metrics_before["abs_rel"], rel_after=metrics_after["abs_rel"],
        deviation=deviation,
        metrics_before=metrics_before, metrics_after=metrics_after, size_before_bytes=int(size_before),
        size_bytes=int(size_bytes), sparse_size_bytes=sparse_bytes, params_before=params_before,
        params_after=params_after, nonzero_params_after=nonzero, macs_before=macs_before, macs_after=macs_after,
        sparsity=prune_result.sparsity if prune_result is not None else None, steps=details)
    report.seconds = time.perf_counter() - t0
    write_artifact(out, format=fmt, scheme=text, precision=precision, file=file.name, source_model=source,
                   calibration=calibration, model=model, extra=report.extra())
    return report


__all__ = [
    "CompressReport",
    "Finetune",
    "SchemeError",
    "Step",
    "compress",
    "format_scheme",
    "parse_scheme",
    "render_synthetic",
]
