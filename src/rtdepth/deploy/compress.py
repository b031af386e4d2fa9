"""``compress``: turn a trained depth model into a compressed artifact by a scheme such as ``prune:0.1+fp16``.

A scheme is steps joined by ``+``, applied left to right (:func:`parse_scheme`):

===============  ============================================================================================
``fp32``         no compression: the float32 ONNX export (the RMS paper's FP32 baseline)
``fp16``         half-precision weights (ONNX, or PyTorch safetensors with ``format="torch"``)
``int8[:M]``     ONNX Runtime static INT8 (QDQ, per-channel weights), calibrated with method M = percentile
                 (default), minmax or entropy on real samples (:mod:`rtdepth.deploy.quantize`)
``ov_int8[:P]``  OpenVINO INT8 through NNCF post-training quantization (preset P = mixed, default, or
                 performance), calibrated on real samples (:mod:`rtdepth.deploy.ov_quantize`); an IR
``ov_bf16``      an OpenVINO IR run in bfloat16 (``INFERENCE_PRECISION_HINT``; fp32 where the CPU lacks it)
``prune:R``      the RMS paper's magnitude pruning to sparsity R ∈ (0, 1), gradual, optional fine-tuning
``sprune:R``     structured channel pruning of the fraction R of the channels (torch-pruning)
===============  ============================================================================================

Pruning steps act on the PyTorch model, so they come first; then at most one precision step (``fp32``,
``fp16``, ``int8``, ``ov_int8`` or ``ov_bf16``); each kind appears once. The artifact is a folder
(:mod:`rtdepth.deploy.artifact`): ``artifact.json`` + ``model.onnx`` (default), ``model.xml`` + ``model.bin``
(``format="openvino"``, the format of the ``ov_*`` schemes; ``fp32`` can be written so too) or ``model/`` (a
PyTorch model folder, ``format="torch"``, not for ``int8`` or ``sprune``); schemes with ``prune`` add
``weights.sparse.safetensors`` (the pruned weights stored as bit mask + non-zeros, :mod:`rtdepth.deploy.sparse`:
the true compressed size; rebuild the model with
:func:`rtdepth.deploy.prune.load_sparse_model`); schemes with ``sprune`` add ``pruned_torch/`` (the pruned
PyTorch model with its channel plan, :func:`rtdepth.deploy.prune.load_pruned_model`). ``artifact.json``
records the scheme, source model, calibration set and the report: REL (abs_rel) before and after on the
evaluation set, sizes, parameters, MACs, sparsity, and what each step did.

:func:`compress` runs named steps, each a function a reader (or a test) can take alone:
:func:`plan_compression` (validate the scheme against the options) → :func:`open_sets` (evaluation set and
fine-tuning data) → :func:`measure_model` (REL before) → :func:`apply_model_steps` (pruning, with
fine-tuning) → :func:`write_pruned_forms` (sparse / channel-plan files) → :func:`write_precision` (export,
then fp16 / INT8 / OpenVINO) → :func:`measure_artifact` (REL after, as :func:`~rtdepth.deploy.load_runtime`
runs it) → ``artifact.json``.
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

from ..metrics import DEPTH_KEYS
from ..models import count_macs, count_parameters
from ..models.base import DepthModel
from .finetune import Finetune, open_data

STEP_KINDS = ("fp32", "fp16", "int8", "ov_int8", "ov_bf16", "prune", "sprune")
MODEL_STEPS = ("prune", "sprune")
PRECISION_STEPS = ("fp32", "fp16", "int8", "ov_int8", "ov_bf16")
OPENVINO_STEPS = ("ov_int8", "ov_bf16")
#: the artifact precision each precision step writes
STEP_PRECISION = {"fp32": "fp32", "fp16": "fp16", "int8": "int8", "ov_int8": "int8", "ov_bf16": "bf16"}
FORMATS = ("onnx", "openvino", "torch")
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
    from .ov_quantize import PRESETS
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
                              f"entropy|percentile], ov_int8[:mixed|performance], ov_bf16, prune:R and sprune:R")
        if name in MODEL_STEPS:
            if not sep or not arg:
                raise SchemeError(f"scheme {scheme!r}: step {part!r} needs a ratio, e.g. {name}:0.1")
            step = Step(name, ratio=_ratio(arg, scheme, part))
        elif name == "int8":
            if sep and arg not in CALIBRATION_METHODS:
                raise SchemeError(f"scheme {scheme!r}: step {part!r}: calibration method must be one of "
                                  f"{list(CALIBRATION_METHODS)}, got {arg!r}")
            step = Step(name, method=arg if sep else None)
        elif name == "ov_int8":
            if sep and arg not in PRESETS:
                raise SchemeError(f"scheme {scheme!r}: step {part!r}: NNCF preset must be one of {list(PRESETS)}, "
                                  f"got {arg!r}")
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
_open_data = open_data  # the one opener of "KIND:ROOT" specs for evaluation, calibration and fine-tuning data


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
def measure_model(model: Any, dataset: Any, progress: bool = False, what: str = "eval") -> dict[str, float]:
    """The depth metrics (:data:`rtdepth.metrics.DEPTH_KEYS`) of ``model`` (or a runtime) on ``dataset``,
    protocol ``none``."""
    from ..engine import evaluate

    res = evaluate(model, dataset, protocol="none", batch_size=4, progress=progress, description=what)
    return {k: float(res[k]) for k in DEPTH_KEYS if k in res}


_evaluate = measure_model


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


def _prepare_out(out: Path, overwrite: bool) -> None:
    from .artifact import ARTIFACT_NAME

    owned = [ARTIFACT_NAME, "model.onnx", "model.xml", "model.bin", "model", SPARSE_NAME, PRUNED_TORCH_NAME]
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


# --- the steps of compress ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CompressOptions:
    """How :func:`compress` applies a scheme (every field has the default the command line uses).

    ``format``: ``"onnx"`` (default), ``"openvino"`` (default of the ``ov_*`` schemes) or ``"torch"``.
    ``calib_samples`` calibration images, evenly spaced over the calibration data, of split ``calib_split``
    (``None``/``""``: the whole dataset, the rule of ``eval --split ''``); ``eval_split`` likewise.
    ``prune_scope``: ``"layer"`` or ``"global"`` magnitude ranking; ``prune_steps``: gradual steps (default with
    fine-tuning :data:`DEFAULT_PRUNE_STEPS`, without 1). ``exclude``: INT8 nodes kept in float (``"head"``,
    ``"none"`` or node names); ``activation_type``: ONNX Runtime INT8 activations ``"quint8"`` or
    ``"qint8"``; ``importance``: structured-pruning importance (``"balanced"``/``"magnitude"``); ``round_to``:
    structured pruning keeps channel counts that are multiples of this (default 16, the floats of an AVX-512
    register, which ONNX Runtime's NCHWc kernels block by; ``None`` prunes exactly ``R``; docs/BENCHMARKS.md
    compares both).
    """

    format: str | None = None
    calib_samples: int = 32
    calib_split: str | None = None
    eval_split: str | None = None
    prune_scope: str = "layer"
    prune_steps: int | None = None
    exclude: str | Sequence[str] = "head"
    activation_type: str = "quint8"
    importance: str = "balanced"
    round_to: int | None = 16


@dataclass
class CompressPlan:
    """A validated scheme: its steps, canonical text, artifact format and precision step."""

    steps: list[Step]
    text: str
    format: str
    precision_step: Step
    options: CompressOptions

    @property
    def kinds(self) -> dict[str, Step]:
        return {s.kind: s for s in self.steps}

    @property
    def precision(self) -> str:
        """The artifact's precision (``fp32``, ``fp16``, ``int8``, ``bf16``)."""
        return STEP_PRECISION[self.precision_step.kind]


def plan_compression(scheme: str | Sequence[Step], options: CompressOptions) -> CompressPlan:
    """Step 1: parse ``scheme`` and check it against ``options`` (format, pruning steps, calibration count)."""
    steps = parse_scheme(scheme) if isinstance(scheme, str) else list(scheme)
    if not steps or not all(isinstance(s, Step) for s in steps):
        raise SchemeError(f"scheme must be a string or a non-empty list of Step, got {scheme!r}")
    text = format_scheme(steps)
    kinds = {s.kind for s in steps}
    openvino = bool(kinds & set(OPENVINO_STEPS))
    fmt = options.format or ("openvino" if openvino else "onnx")
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {list(FORMATS)}, got {fmt!r}")
    if openvino and fmt != "openvino":
        raise ValueError(f"scheme {text!r}: writes an OpenVINO IR; format {fmt!r} is not possible")
    if fmt == "openvino" and kinds & {"fp16", "int8"}:
        raise ValueError(f"scheme {text!r}: format 'openvino' takes fp32, ov_int8 or ov_bf16 (fp16 and int8 are "
                         f"ONNX Runtime schemes; OpenVINO runs those ONNX artifacts too)")
    if fmt == "torch" and "int8" in kinds:
        raise ValueError(f"scheme {text!r}: format 'torch' is not possible (INT8 runs in ONNX Runtime)")
    if fmt == "torch" and "sprune" in kinds:
        raise ValueError(f"scheme {text!r}: format 'torch' is not possible (a channel-pruned model no longer fits "
                         f"its registry config; its PyTorch form is written to {PRUNED_TORCH_NAME}/ beside the ONNX "
                         f"artifact)")
    ps = options.prune_steps
    if ps is not None and (int(ps) != ps or ps < 1):
        raise ValueError(f"prune_steps must be a positive integer, got {ps!r}")
    if options.calib_samples < 1:
        raise ValueError(f"calib_samples must be >= 1, got {options.calib_samples}")
    precision_step = next((s for s in steps if s.kind in PRECISION_STEPS), Step("fp32"))
    return CompressPlan(steps=steps, text=text, format=fmt, precision_step=precision_step, options=options)


def open_sets(model: DepthModel, plan: CompressPlan, eval_data: Any, finetune: Any
              ) -> tuple[Any, str, Finetune | None]:
    """Step 2: ``(evaluation set, its description, the fine-tuning record or None)``. ``eval_data`` ``None``
    renders a fresh synthetic test set; ``finetune`` is a :class:`~rtdepth.deploy.finetune.Finetune`, or data
    for one epoch, and applies only to schemes that prune."""
    if eval_data is None:
        eval_set, eval_desc = render_synthetic(model, EVAL_SEED)
    else:
        eval_set, eval_desc = open_data(eval_data, plan.options.eval_split, "evaluation")
    ft = None
    if finetune is not None and any(s.kind in MODEL_STEPS for s in plan.steps):
        ft = finetune if isinstance(finetune, Finetune) else Finetune(data=finetune)
        ft.open()  # a bad spec fails here, before any work
    return eval_set, eval_desc, ft


def _default_steps(kind: str, finetune: Finetune | None) -> int:
    return DEFAULT_PRUNE_STEPS[kind] if finetune is not None and finetune.total_steps() > 0 else 1


def apply_model_steps(model: DepthModel, plan: CompressPlan, finetune: Finetune | None,
                      progress: bool = False) -> tuple[dict[str, Any], Any]:
    """Step 3: the pruning steps, in place, with fine-tuning between their gradual steps;
    ``(what each did, the magnitude-pruning result or None)``."""
    from . import prune as P

    o = plan.options
    details: dict[str, Any] = {}
    if finetune is not None:
        details["finetune"] = finetune.describe()
    prune_result = None
    for step in plan.steps:
        if step.kind == "sprune":
            res = P.structured_prune(model, step.ratio, steps=o.prune_steps or _default_steps("sprune", finetune),
                                     finetune=finetune, importance=o.importance, round_to=o.round_to,
                                     progress=progress)
            details["sprune"] = res.to_dict()
        elif step.kind == "prune":
            prune_result = P.magnitude_prune(model, step.ratio, scope=o.prune_scope,
                                             steps=o.prune_steps or _default_steps("prune", finetune),
                                             finetune=finetune, progress=progress)
            details["prune"] = prune_result.to_dict()
    model.eval()
    return details, prune_result


def write_pruned_forms(model: DepthModel, plan: CompressPlan, out: Path, prune_result: Any,
                       details: dict[str, Any]) -> int | None:
    """Step 4: the channel-pruned PyTorch folder (``sprune``) and the sparse weights file (``prune``); returns
    the sparse file's size in bytes (or ``None``)."""
    from . import prune as P

    if "sprune" in plan.kinds:
        P.save_pruned_model(model, out / PRUNED_TORCH_NAME)
    if prune_result is None:
        return None
    info = P.save_sparse_model(model, out / SPARSE_NAME,
                               dtype=torch.float16 if plan.precision == "fp16" else None)
    details["sparse_file"] = {"file": SPARSE_NAME, **info}
    return int(info["file_bytes"])


def _calibration_set(model: DepthModel, calib: Any, split: str | None, samples: int) -> tuple[Any, list[str], str]:
    from .quantize import calibration_images

    if calib is None:
        cal_set, cal_desc = render_synthetic(model, CALIB_SEED)
    else:
        cal_set, cal_desc = open_data(calib, split, "calibration")
    images, names = calibration_images(cal_set, tuple(model.input_size), samples)
    return images, names, cal_desc


def write_precision(model: DepthModel, plan: CompressPlan, out: Path, source: str | None, eval_set: Any,
                    details: dict[str, Any], calib: Any = None) -> tuple[Path, dict[str, Any] | None]:
    """Step 5: write the model file of the artifact — the PyTorch folder, or the ONNX export (verified on
    evaluation images) with the precision step applied (fp16, ONNX Runtime INT8), or the OpenVINO IR (fp32,
    bf16, NNCF INT8) — with the ``rtdepth.*`` metadata; ``(file, calibration record or None)``."""
    from .artifact import onnx_metadata
    from .export import export_onnx
    from .quantize import DEFAULT_METHOD, convert_fp16, load_onnx, quantize_int8, save_onnx, set_metadata

    step, o = plan.precision_step, plan.options
    if plan.format == "torch":
        file = out / "model"
        (copy.deepcopy(model).half() if plan.precision == "fp16" else model).save_pretrained(file)
        return file, None
    calibration = None
    meta = onnx_metadata(model, source_model=source, precision=plan.precision, scheme=plan.text)
    verify_imgs = [eval_set[i]["image"] for i in range(min(4, len(eval_set)))]
    with tempfile.TemporaryDirectory(prefix="rtdepth-compress-") as tmp:
        fp32 = Path(tmp) / "fp32.onnx"
        exp = export_onnx(model, fp32, verify=True, samples=verify_imgs, source_model=source)
        details["export"] = {"exporter": exp.exporter, "opset": exp.opset, "fp32_bytes": exp.size_bytes,
                             "max_rel_error": exp.verification.max_rel if exp.verification else None}
        if step.kind in ("int8", "ov_int8"):
            images, names, cal_desc = _calibration_set(model, calib, o.calib_split, o.calib_samples)
            calibration = {"data": cal_desc, "samples": len(names),
                           "names": names[:8] + (["…"] if len(names) > 8 else [])}
        if plan.format == "openvino":
            from .ov_quantize import quantize_ov_int8, read_ov_model, save_ir, set_rt_metadata

            file = out / "model.xml"
            if step.kind == "ov_int8":
                q = quantize_ov_int8(fp32, file, images, exclude=o.exclude, preset=step.method or "mixed",
                                     metadata=meta)
                calibration.update({"method": f"nncf ptq ({q.preset})", "ops_excluded": q.excluded,
                                    "fake_quantize": q.fake_quantize})
                details["ov_int8"] = {"fake_quantize": q.fake_quantize, "excluded": len(q.excluded)}
            else:  # fp32 weights; bf16 is the runtime's precision hint
                ir = read_ov_model(fp32)
                set_rt_metadata(ir, meta)
                save_ir(ir, file)
            return file, calibration
        file = out / "model.onnx"
        if step.kind == "fp16":
            convert_fp16(fp32, file)
        elif step.kind == "int8":
            method = step.method or DEFAULT_METHOD
            q = quantize_int8(fp32, file, images, method=method, activation_type=o.activation_type,
                              exclude=o.exclude)
            calibration.update({"method": method, "activation_type": q.activation_type,
                                "weight_type": q.weight_type, "per_channel": q.per_channel,
                                "reduce_range": q.reduce_range, "nodes_excluded": q.nodes_excluded})
            details["int8"] = {"ops_after": q.ops_after}
        else:
            shutil.copyfile(fp32, file)
    proto = load_onnx(file)
    set_metadata(proto, meta)
    save_onnx(proto, file)
    return file, calibration


def measure_artifact(file: Path, original: DepthModel, eval_set: Any, progress: bool = False
                     ) -> tuple[dict[str, float], float, Any]:
    """Step 6: ``(metrics, deviation from the original model, the runtime)`` of the written artifact, run as
    :func:`~rtdepth.deploy.load_runtime` runs it (its own backend and precision)."""
    from .runtime import load_runtime

    runtime = load_runtime(file)
    metrics = measure_model(runtime, eval_set, progress, "eval (after)")
    return metrics, _deviation(original, runtime, eval_set), runtime


# --- compress -----------------------------------------------------------------------------------------------
def compress(
    model_or_path: Any,
    scheme: str | Sequence[Step],
    out: str | os.PathLike,
    calib: Any = None,
    finetune: Finetune | Any = None,
    eval_data: Any = None,
    *,
    options: CompressOptions | None = None,
    overwrite: bool = False,
    progress: bool = False,
    **option_values: Any,
) -> CompressReport:
    """Compress ``model_or_path`` (a ``DepthModel``, model folder or run folder) by ``scheme`` into the artifact
    folder ``out`` and measure REL before and after (the steps are in the module docstring).

    ``calib``: INT8 calibration data (``"KIND:ROOT"`` or a dataset; ``None`` renders a synthetic set).
    ``finetune``: a :class:`~rtdepth.deploy.finetune.Finetune` (or data, for one epoch) to fine-tune between
    pruning steps. ``eval_data``: where REL is measured (``None`` renders a fresh synthetic test set).
    ``options`` (:class:`CompressOptions`), or its fields as keywords (``format="torch"``, ``calib_samples=16``…).
    """
    from dataclasses import fields, replace

    t0 = time.perf_counter()
    names = {f.name for f in fields(CompressOptions)}
    unknown = sorted(set(option_values) - names)
    if unknown:
        raise TypeError(f"compress() got unknown option(s) {unknown}; options are {sorted(names)}")
    opts = replace(options or CompressOptions(), **option_values)
    plan = plan_compression(scheme, opts)
    out = Path(out)

    model, source, size_before = _load_source(model_or_path)
    _prepare_out(out, overwrite)
    eval_set, eval_desc, ft = open_sets(model, plan, eval_data, finetune)

    metrics_before = measure_model(model, eval_set, progress, "eval (before)")
    original = copy.deepcopy(model)  # the uncompressed model, to measure the deviation
    params_before = count_parameters(model)
    macs_before = count_macs(model, tuple(model.input_size))

    details, prune_result = apply_model_steps(model, plan, ft, progress)
    sparse_bytes = write_pruned_forms(model, plan, out, prune_result, details)
    nonzero = sum(int(torch.count_nonzero(p)) for p in model.parameters())
    params_after = count_parameters(model)
    macs_after = count_macs(model, tuple(model.input_size))

    file, calibration = write_precision(model, plan, out, source, eval_set, details, calib)
    metrics_after, deviation, runtime = measure_artifact(file, original, eval_set, progress)
    details["runtime"] = {"name": runtime.name, "precision": runtime.precision,
                          "notes": list(getattr(runtime, "notes", []))}
    size_bytes = sum(p.stat().st_size for p in runtime.files()) if plan.format != "torch" else _folder_bytes(file)
    report = CompressReport(
        scheme=plan.text, out=out, format=plan.format, precision=plan.precision, source_model=source,
        calibration=calibration, eval_data=eval_desc, rel_before=metrics_before["abs_rel"],
        rel_after=metrics_after["abs_rel"], deviation=deviation,
        metrics_before=metrics_before, metrics_after=metrics_after, size_before_bytes=int(size_before),
        size_bytes=int(size_bytes), sparse_size_bytes=sparse_bytes, params_before=params_before,
        params_after=params_after, nonzero_params_after=nonzero, macs_before=macs_before, macs_after=macs_after,
        sparsity=prune_result.sparsity if prune_result is not None else None, steps=details)
    report.seconds = time.perf_counter() - t0
    from .artifact import write_artifact

    write_artifact(out, format=plan.format, scheme=plan.text, precision=plan.precision, file=file.name,
                   source_model=source, calibration=calibration, model=model, extra=report.extra())
    return report


__all__ = [
    "CompressOptions",
    "CompressPlan",
    "CompressReport",
    "Finetune",
    "SchemeError",
    "Step",
    "apply_model_steps",
    "compress",
    "format_scheme",
    "measure_artifact",
    "measure_model",
    "open_sets",
    "parse_scheme",
    "plan_compression",
    "render_synthetic",
    "write_precision",
    "write_pruned_forms",
]
