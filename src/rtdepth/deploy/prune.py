"""Pruning: the RMS paper's magnitude pruning (unstructured), structured channel pruning (torch-pruning), with
optional fine-tuning between the steps (:mod:`rtdepth.deploy.finetune`), and saving/loading pruned models.

**Magnitude pruning** (RMS paper §3.3, after its reference [80], TF-MOT's ``prune_low_magnitude``): the
prunable weights are the kernels of every convolution, transposed convolution and linear layer (not biases,
not BatchNorm). For a target sparsity s the weights of smallest |w| are set to zero:

* ``scope="layer"`` (default, as TF-MOT: every layer at the same sparsity): in layer l with n_l weights the
  k_l = round(s·n_l) smallest |w| are zeroed;
* ``scope="global"``: the k = round(s·N) smallest |w| over all N prunable weights are zeroed.

Applied gradually, as the paper does ("incrementally increased the number of weights set to zero"): k steps of
increasing sparsity on Zhu & Gupta's cubic schedule (TF-MOT's ``PolynomialDecay``, power 3)

    s_i = R · (1 − (1 − i/k)³),  i = 1 … k   (s_k = R)

with optional fine-tuning after each step, the masks held fixed (masked weights and their gradients are
zeroed at every optimiser step). Weights pruned at one step rank below every kept weight at the next, so the
masks only grow. Without fine-tuning the gradual schedule ends exactly where one-shot pruning at R does.

**Structured pruning** (``sprune``): whole channels are removed with torch-pruning's dependency graph
(``MetaPruner``, L2 magnitude importance, the 1-channel output head ignored), so parameters, MACs and latency
shrink. torch-pruning's group "mean" divides the summed importance of a channel by the number of layers in
the group, not by the number of layers that hold that channel; in SPEED's decoder a transposed conv's output
and a raw depthwise skip are concatenated into one group, and the transposed conv's channels, held by fewer
layers, then look unimportant and were cut from 128 to 12 channels while the skip kept all of its channels.
:class:`BalancedMagnitudeImportance` normalises each layer's L2 importance by its mean and averages per channel
over the layers that hold it, which prunes every layer of SPEED at about the target ratio (FastDepth, which has
no concatenations, is pruned identically by both).

A structurally pruned model no longer matches its registry config. :func:`save_pruned_model` writes the usual
``config.json`` + ``model.safetensors`` plus the **channel plan** (``channel_plan`` in config.json: the channel
counts of every convolution, BatchNorm and linear layer); :func:`load_pruned_model` rebuilds the registry model,
resizes its layers to the plan and loads the weights strictly (no pickle, unlike ``torch.save`` of the module or
``torch_pruning.state_dict``, which pickles each module's ``__dict__``).
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import torch
from torch import nn

from ..models import count_macs, count_parameters
from ..models.base import CONFIG_NAME, WEIGHTS_NAME, DepthModel
from ..utils import write_json_atomic
from .finetune import Finetune, finetune_model

SCOPES = ("layer", "global")
IMPORTANCES = ("balanced", "magnitude")
PRUNABLE_TYPES: tuple[type[nn.Module], ...] = (nn.Conv1d, nn.Conv2d, nn.Conv3d, nn.ConvTranspose1d,
                                               nn.ConvTranspose2d, nn.ConvTranspose3d, nn.Linear)
PLAN_KEY = "channel_plan"


# --- magnitude (unstructured) pruning ---------------------------------------------------------------------
def prunable_weights(model: nn.Module, exclude: Sequence[str] = ()) -> dict[str, nn.Parameter]:
    """``{"<module>.weight": weight}`` of every conv / transposed conv / linear layer of ``model``, in module
    order, except modules whose name matches one of the shell patterns ``exclude``."""
    out: dict[str, nn.Parameter] = {}
    for name, module in model.named_modules():
        if isinstance(module, PRUNABLE_TYPES) and getattr(module, "weight", None) is not None:
            if any(fnmatch.fnmatch(name, pat) for pat in exclude):
                continue
            out[f"{name}.weight" if name else "weight"] = module.weight
    return out


def check_ratio(ratio: float, what: str = "pruning ratio") -> float:
    """``ratio`` as a float in [0, 1) or a ``ValueError`` naming ``what``."""
    try:
        r = float(ratio)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number in [0, 1), got {ratio!r}") from None
    if not 0.0 <= r < 1.0 or math.isnan(r):
        raise ValueError(f"{what} must lie in [0, 1), got {ratio!r}")
    return r


def sparsity_schedule(ratio: float, steps: int, power: float = 3.0) -> list[float]:
    """Zhu & Gupta's gradual schedule ``s_i = R·(1 − (1 − i/k)^power)`` for ``i = 1 … k``; the last is ``R``."""
    ratio = check_ratio(ratio)
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    k = int(steps)
    return [ratio if i == k else ratio * (1.0 - (1.0 - i / k) ** power) for i in range(1, k + 1)]


def magnitude_masks(weights: Mapping[str, torch.Tensor], sparsity: float, scope: str = "layer",
                    masks: Mapping[str, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
    """Keep-masks (``True`` = kept) zeroing the smallest |w| at ``sparsity`` (see the module docstring).

    Entries already pruned in ``masks`` score −1, below every |w|, so they are pruned first and stay pruned.
    Exactly round(s·n_l) per layer (``scope="layer"``) or round(s·N) in all (``"global"``) are pruned; ties in
    |w| are broken by ``torch.topk``.
    """
    sparsity = check_ratio(sparsity, "sparsity")
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {list(SCOPES)}, got {scope!r}")
    scores: dict[str, torch.Tensor] = {}
    for name, w in weights.items():
        s = w.detach().abs().float().reshape(-1).clone()
        if masks is not None and name in masks:
            s[~masks[name].reshape(-1).to(s.device)] = -1.0
        scores[name] = s
    out: dict[str, torch.Tensor] = {}
    if scope == "layer":
        for name, s in scores.items():
            k = int(round(sparsity * s.numel()))
            keep = torch.ones_like(s, dtype=torch.bool)
            if k > 0:
                keep[torch.topk(s, k, largest=False).indices] = False
            out[name] = keep.reshape(weights[name].shape)
        return out
    flat = torch.cat(list(scores.values())) if scores else torch.zeros(0)
    k = int(round(sparsity * flat.numel()))
    keep = torch.ones_like(flat, dtype=torch.bool)
    if k > 0:
        keep[torch.topk(flat, k, largest=False).indices] = False
    start = 0
    for name, s in scores.items():
        out[name] = keep[start:start + s.numel()].reshape(weights[name].shape)
        start += s.numel()
    return out


@torch.no_grad()
def apply_masks(weights: Mapping[str, torch.Tensor], masks: Mapping[str, torch.Tensor]) -> None:
    """Zero (+0.0) the entries of each weight where its mask is ``False``, in place."""
    for name, mask in masks.items():
        weights[name].masked_fill_(~mask.to(weights[name].device), 0.0)


def sparsity_of(weights: Mapping[str, torch.Tensor]) -> tuple[int, int]:
    """``(zeros, total)`` over ``weights``."""
    zeros = sum(int((w == 0).sum()) for w in weights.values())
    return zeros, sum(w.numel() for w in weights.values())


@dataclass
class PruneResult:
    """What :func:`magnitude_prune` did: the schedule, the achieved sparsity, per-layer counts."""

    ratio: float
    scope: str
    steps: int
    schedule: list[float]
    prunable: int
    zeros: int
    per_layer: dict[str, list[int]]  # name -> [numel, zeros]
    finetune_steps: int = 0
    losses: list[float] = field(default_factory=list)

    @property
    def sparsity(self) -> float:
        """Zeros / prunable weights."""
        return self.zeros / max(self.prunable, 1)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["sparsity"] = self.sparsity
        d.pop("per_layer")
        d["losses"] = [round(v, 6) for v in self.losses]
        return d


def magnitude_prune(model: nn.Module, ratio: float, *, scope: str = "layer", steps: int = 1,
                    finetune: Finetune | None = None, exclude: Sequence[str] = (),
                    progress: bool = False) -> PruneResult:
    """Prune ``model`` in place to sparsity ``ratio`` in ``steps`` gradual steps (module docstring), fine-tuning
    ``finetune.total_steps()`` optimiser steps in all (spread evenly over the pruning steps) with the masks
    fixed."""
    ratio = check_ratio(ratio)
    if scope not in SCOPES:
        raise ValueError(f"prune scope must be one of {list(SCOPES)}, got {scope!r}")
    weights = prunable_weights(model, exclude)
    if not weights:
        raise ValueError(f"{type(model).__name__} has no prunable weights (conv / linear kernels)")
    schedule = sparsity_schedule(ratio, steps)
    masks: dict[str, torch.Tensor] | None = None
    losses: list[float] = []
    total_ft = finetune.total_steps() if finetune is not None else 0
    done = 0
    for i, s in enumerate(schedule, start=1):
        masks = magnitude_masks(weights, s, scope, masks)
        apply_masks(weights, masks)
        if finetune is not None and total_ft > 0:
            n = total_ft * i // len(schedule) - done
            if n > 0:
                losses += finetune_model(model, finetune, n, masks=masks, weights=weights, progress=progress,
                                         seed_offset=i)
                done += n
    zeros, total = sparsity_of(weights)
    per_layer = {n: [w.numel(), int((w == 0).sum())] for n, w in weights.items()}
    return PruneResult(ratio=ratio, scope=scope, steps=len(schedule), schedule=schedule, prunable=total,
                       zeros=zeros, per_layer=per_layer, finetune_steps=done, losses=losses)


# --- structured (channel) pruning -------------------------------------------------------------------------
def _balanced_importance_class() -> type:
    import torch_pruning as tp

    class BalancedMagnitudeImportance(tp.importance.MagnitudeImportance):
        """L2 magnitude importance, each layer's scores divided by their mean, averaged per channel over the
        layers that hold the channel (torch-pruning's own "mean" divides by the group's layer count)."""

        def _reduce(self, group_imp, group_idxs):  # noqa: ANN001 - torch-pruning's signature
            if len(group_imp) == 0:
                return group_imp
            n = 1 + max(max(r for r in idxs if r is not None) for idxs in group_idxs
                        if any(r is not None for r in idxs))
            total = torch.zeros(n, dtype=torch.float32)
            count = torch.zeros(n, dtype=torch.float32)
            for imp, idxs in zip(group_imp, group_idxs):
                if any(r is None for r in idxs):
                    continue
                imp = imp.detach().float().cpu()
                imp = imp / imp.mean().clamp_min(1e-12)
                index = torch.as_tensor(idxs, dtype=torch.long)
                total.scatter_add_(0, index, imp)
                count.scatter_add_(0, index, torch.ones_like(imp))
            return total / count.clamp_min(1.0)

    return BalancedMagnitudeImportance


def make_importance(kind: str = "balanced") -> Any:
    """``"balanced"`` (:class:`BalancedMagnitudeImportance`) or ``"magnitude"`` (torch-pruning's
    ``MagnitudeImportance(p=2)`` as is)."""
    import torch_pruning as tp

    if kind == "balanced":
        return _balanced_importance_class()(p=2)
    if kind == "magnitude":
        return tp.importance.MagnitudeImportance(p=2)
    raise ValueError(f"importance must be one of {list(IMPORTANCES)}, got {kind!r}")


def head_layers(model: nn.Module) -> list[nn.Module]:
    """The output layers, never pruned: every conv / linear layer with a single output channel."""
    out = []
    for m in model.modules():
        if isinstance(m, nn.modules.conv._ConvNd) and m.out_channels == 1:
            out.append(m)
        elif isinstance(m, nn.Linear) and m.out_features == 1:
            out.append(m)
    return out


def _unwrapped_parameters(model: nn.Module) -> list[tuple[nn.Parameter, int]]:
    """Parameters owned directly by non-standard modules (e.g. NoEffectSimAM's per-channel α ``[1,C,1,1]``),
    with their channel axis (the first of size > 1), for torch-pruning's ``unwrapped_parameters``."""
    standard = (nn.modules.conv._ConvNd, nn.Linear, nn.modules.batchnorm._BatchNorm, nn.LayerNorm, nn.GroupNorm)
    out: list[tuple[nn.Parameter, int]] = []
    for m in model.modules():
        if isinstance(m, standard):
            continue
        for p in m.parameters(recurse=False):
            dims = [i for i, s in enumerate(p.shape) if s > 1]
            if dims:
                out.append((p, dims[0]))
    return out


def _train_mode_forward(model: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """torch-pruning traces in eval mode; trace in training mode instead (under :func:`_frozen_buffers`)."""
    model.train()
    return model(x)


@contextlib.contextmanager
def _frozen_buffers(model: nn.Module):
    """Run the body with ``model`` in training mode, then restore every buffer (BatchNorm statistics) that
    survived, and the mode: torch-pruning's tracing forward must not change the model's statistics."""
    was_training = model.training
    saved = {k: v.detach().clone() for k, v in model.named_buffers()}
    model.train()
    try:
        yield
    finally:
        with torch.no_grad():
            for k, v in model.named_buffers():
                old = saved.get(k)
                if old is not None and old.shape == v.shape:
                    v.copy_(old)
        model.train(was_training)


@dataclass
class StructuredPruneResult:
    """What :func:`structured_prune` did: parameters and MACs before/after, channels per layer."""

    ratio: float
    steps: int
    importance: str
    params_before: int
    params_after: int
    macs_before: int
    macs_after: int
    channels: dict[str, list[int]]  # layer -> [out channels before, after]
    finetune_steps: int = 0
    losses: list[float] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("channels")
        kept = [a / b for b, a in self.channels.values() if b > 1]
        d["kept_channel_fraction"] = {"min": min(kept), "max": max(kept)} if kept else None
        d["losses"] = [round(v, 6) for v in self.losses]
        return d


def structured_prune(model: DepthModel, ratio: float, *, steps: int = 1, finetune: Finetune | None = None,
                     importance: str = "balanced", round_to: int | None = None,
                     progress: bool = False) -> StructuredPruneResult:
    """Remove the fraction ``ratio`` of the channels of every prunable layer group of ``model`` (in place) with
    torch-pruning, in ``steps`` iterative steps (linear ratio schedule), fine-tuning ``finetune.total_steps()`` in all
    between them. The single-channel head is ignored. ``round_to`` keeps each group's channel count a multiple of
    it (torch-pruning rounds a group as a whole: the inputs of a concatenation are not aligned one by one)."""
    import torch_pruning as tp

    ratio = check_ratio(ratio, "structured pruning ratio")
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    size = tuple(model.input_size)
    device = next(model.parameters()).device
    example = torch.rand(2, 3, *size, device=device)
    before = {n: m.out_channels for n, m in model.named_modules() if isinstance(m, nn.modules.conv._ConvNd)}
    params_before, macs_before = count_parameters(model), count_macs(model, size)
    was_training = model.training
    with _frozen_buffers(model):  # traced in training mode: train-only paths (NoEffectSimAM's α) are seen
        pruner = tp.pruner.MetaPruner(model, example, importance=make_importance(importance), pruning_ratio=ratio,
                                      iterative_steps=int(steps), ignored_layers=head_layers(model),
                                      unwrapped_parameters=_unwrapped_parameters(model) or None, round_to=round_to,
                                      forward_fn=_train_mode_forward)
    losses: list[float] = []
    total_ft = finetune.total_steps() if finetune is not None else 0
    done = 0
    for i in range(1, int(steps) + 1):
        with _frozen_buffers(model):
            pruner.step()
        if finetune is not None and total_ft > 0:
            n = total_ft * i // int(steps) - done
            if n > 0:
                losses += finetune_model(model, finetune, n, progress=progress, seed_offset=i)
                done += n
    after = {n: m.out_channels for n, m in model.named_modules() if isinstance(m, nn.modules.conv._ConvNd)}
    with torch.no_grad():
        out = model.eval()(example)
    model.train(was_training)
    if out.shape[1] != 1:
        raise RuntimeError(f"structured pruning broke the output: {tuple(out.shape)}")
    return StructuredPruneResult(ratio=ratio, steps=int(steps), importance=importance,
                                 params_before=params_before, params_after=count_parameters(model),
                                 macs_before=macs_before, macs_after=count_macs(model, size),
                                 channels={n: [before[n], after[n]] for n in before}, finetune_steps=done,
                                 losses=losses)


# --- the channel plan: saving and loading a structurally pruned model --------------------------------------
_PLAN_ATTRS: tuple[tuple[type[nn.Module], tuple[str, ...]], ...] = (
    (nn.modules.conv._ConvNd, ("in_channels", "out_channels", "groups")),
    (nn.modules.batchnorm._BatchNorm, ("num_features",)),
    (nn.Linear, ("in_features", "out_features")),
    (nn.LayerNorm, ("normalized_shape",)),
    (nn.GroupNorm, ("num_channels",)),
)


def _plan_attrs(module: nn.Module) -> tuple[str, ...]:
    for cls, attrs in _PLAN_ATTRS:
        if isinstance(module, cls):
            return attrs
    return ()


def channel_plan(model: nn.Module) -> dict[str, dict[str, Any]]:
    """The channel counts of every conv, norm and linear layer: ``{module name: {attribute: value}}``."""
    plan: dict[str, dict[str, Any]] = {}
    for name, m in model.named_modules():
        attrs = _plan_attrs(m)
        if attrs:
            plan[name] = {a: (list(v) if isinstance(v, tuple) else v) for a in attrs for v in [getattr(m, a)]}
    return plan


def apply_channel_plan(model: nn.Module, plan: Mapping[str, Mapping[str, Any]],
                       state: Mapping[str, torch.Tensor], where: str = "channel plan") -> nn.Module:
    """Resize ``model``'s layers in place to ``plan`` and its tensors to the shapes in ``state`` (values
    uninitialised: load ``state`` next). Errors name the layer that does not fit."""
    modules = dict(model.named_modules())
    for name, attrs in plan.items():
        if name not in modules:
            raise ValueError(f"{where}: layer {name!r} does not exist in {type(model).__name__}")
        m = modules[name]
        allowed = _plan_attrs(m)
        for a, v in attrs.items():
            if a not in allowed:
                raise ValueError(f"{where}: layer {name!r} ({type(m).__name__}) has no resizable attribute {a!r}")
            setattr(m, a, tuple(v) if isinstance(v, list) else int(v))
    for key, t in state.items():
        mod_name, _, attr = key.rpartition(".")
        m = modules.get(mod_name)
        if m is None:
            continue  # reported by load_state_dict(strict=True)
        if attr in m._parameters and m._parameters[attr] is not None:
            p = m._parameters[attr]
            if tuple(p.shape) != tuple(t.shape):
                m._parameters[attr] = nn.Parameter(torch.empty(t.shape, dtype=p.dtype, device=p.device),
                                                   requires_grad=p.requires_grad)
        elif attr in m._buffers and m._buffers[attr] is not None:
            b = m._buffers[attr]
            if tuple(b.shape) != tuple(t.shape):
                m._buffers[attr] = torch.empty(t.shape, dtype=b.dtype, device=b.device)
    return model


def is_structurally_pruned(model: nn.Module) -> bool:
    """True when ``model``'s layer shapes differ from those of a fresh registry model of the same config."""
    from ..models import create_model

    ref = create_model(model.model_name, **model.model_config)
    return channel_plan(ref) != channel_plan(model)


def save_pruned_model(model: DepthModel, directory: str | os.PathLike) -> Path:
    """``save_pretrained`` plus the channel plan in ``config.json`` (see :func:`load_pruned_model`)."""
    directory = Path(model.save_pretrained(directory))
    cfg = model.config_json()
    cfg[PLAN_KEY] = channel_plan(model)
    write_json_atomic(directory / CONFIG_NAME, cfg)
    return directory


def load_pruned_model(directory: str | os.PathLike, map_location: str = "cpu") -> DepthModel:
    """Load a folder written by :func:`save_pruned_model` (or a plain ``save_pretrained`` folder): the registry
    model of its config, resized to its channel plan, with its weights loaded strictly."""
    from safetensors.torch import load_file

    from ..models.base import read_model_config

    directory = Path(directory)
    cfg = read_model_config(directory)
    weights = directory / WEIGHTS_NAME
    if not weights.is_file():
        raise FileNotFoundError(f"{weights}: missing weights file")
    state = load_file(str(weights), device=map_location)
    return build_model(cfg, state, where=str(directory / CONFIG_NAME))


def build_model(cfg: Mapping[str, Any], state: Mapping[str, torch.Tensor], where: str = "config") -> DepthModel:
    """A registry model from ``cfg`` (a ``config.json`` dict, optionally with a channel plan) holding ``state``."""
    from ..models import create_model

    try:
        model = create_model(cfg["rtdepth_model"], **cfg.get("config", {}))
    except (KeyError, ValueError, TypeError) as err:
        raise ValueError(f"{where}: cannot build model {cfg.get('rtdepth_model')!r}: {err}") from err
    plan = cfg.get(PLAN_KEY)
    if plan is not None:
        if not isinstance(plan, dict):
            raise ValueError(f"{where}: {PLAN_KEY!r} must be an object of layer name -> channel counts")
        apply_channel_plan(model, plan, state, where=where)
    try:
        model.load_state_dict(dict(state), strict=True)
    except RuntimeError as err:
        raise ValueError(f"{where}: the weights do not fit model {cfg['rtdepth_model']!r}"
                         f"{' with its channel plan' if plan else ''}: {str(err).splitlines()[0]}") from err
    return model.float().eval()


# --- sparse storage of a pruned model ---------------------------------------------------------------------
def save_sparse_model(model: DepthModel, path: str | os.PathLike, dtype: torch.dtype | None = None) -> dict[str, int]:
    """Write ``model``'s state sparsely (:mod:`rtdepth.deploy.sparse`) with its config (and channel plan, if
    structurally pruned) in the metadata; ``dtype`` casts floating-point tensors (e.g. ``torch.float16``)."""
    from .sparse import save_sparse_state

    state = {}
    for k, v in model.state_dict().items():
        v = v.detach().cpu()
        state[k] = v.to(dtype) if dtype is not None and v.is_floating_point() else v
    cfg = model.config_json()
    if is_structurally_pruned(model):
        cfg[PLAN_KEY] = channel_plan(model)
    return save_sparse_state(state, path, metadata={"rtdepth.config": json.dumps(cfg)})


def load_sparse_model(path: str | os.PathLike) -> DepthModel:
    """Rebuild the model saved by :func:`save_sparse_model` (re-densified, fp32, eval mode)."""
    from .sparse import SparseFormatError, load_sparse_state, read_sparse_metadata

    meta = read_sparse_metadata(path)
    try:
        cfg = json.loads(meta["rtdepth.config"])
    except (KeyError, json.JSONDecodeError) as err:
        raise SparseFormatError(f"{path}: no model config in the metadata ({err})") from err
    return build_model(cfg, load_sparse_state(path), where=str(path))


__all__ = [
    "PruneResult",
    "StructuredPruneResult",
    "apply_channel_plan",
    "apply_masks",
    "build_model",
    "channel_plan",
    "head_layers",
    "load_pruned_model",
    "load_sparse_model",
    "magnitude_masks",
    "magnitude_prune",
    "make_importance",
    "prunable_weights",
    "save_pruned_model",
    "save_sparse_model",
    "sparsity_of",
    "sparsity_schedule",
    "structured_prune",
]
