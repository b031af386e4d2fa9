"""Optimisers and learning-rate schedules from their config sections (see :class:`SchedConfig` for the maths)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import torch
from torch.optim.lr_scheduler import LambdaLR, LRScheduler, OneCycleLR

from .config import OptimConfig, SchedConfig


def parameter_groups(model: torch.nn.Module, encoder_lr_mult: float, lr: float) -> list[dict]:
    """Trainable parameters in two groups: the rest at ``lr`` (first, so that schedules read its lr) and
    those of ``model.encoder`` at ``lr · encoder_lr_mult`` (discriminative fine-tuning: a pretrained
    encoder moves less than the decoder). A model without an ``encoder`` attribute raises ``ValueError``."""
    encoder = getattr(model, "encoder", None)
    if not isinstance(encoder, torch.nn.Module):
        raise ValueError(f"optim.encoder_lr_mult: model {type(model).__name__} has no 'encoder' submodule")
    enc_ids = {id(p) for p in encoder.parameters()}
    rest = [p for p in model.parameters() if p.requires_grad and id(p) not in enc_ids]
    enc = [p for p in encoder.parameters() if p.requires_grad]
    return [g for g in ({"params": rest, "lr": lr}, {"params": enc, "lr": lr * encoder_lr_mult}) if g["params"]]


def build_optimizer(params: Iterable[torch.nn.Parameter] | torch.nn.Module, cfg: OptimConfig) -> torch.optim.Optimizer:
    """Adam (optionally AMSGrad; SPEED), AdamW (decoupled weight decay; EMTNet) or SGD with momentum.

    ``params``: parameters, or a model (then ``cfg.encoder_lr_mult`` ≠ 1 gives its encoder that lr factor,
    :func:`parameter_groups`)."""
    if isinstance(params, torch.nn.Module):
        params = (parameter_groups(params, cfg.encoder_lr_mult, cfg.lr) if cfg.encoder_lr_mult != 1.0
                  else params.parameters())
    params = [p for p in params if isinstance(p, dict) or p.requires_grad]
    if not params:
        raise ValueError("optim: the model has no trainable parameters")
    if cfg.name == "adam":
        return torch.optim.Adam(params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay,
                                amsgrad=cfg.amsgrad)
    if cfg.name == "adamw":
        return torch.optim.AdamW(params, lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay,
                                 amsgrad=cfg.amsgrad)
    return torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay,
                           nesterov=cfg.nesterov)


def build_scheduler(optimizer: torch.optim.Optimizer, cfg: SchedConfig, total_steps: int,
                    steps_per_epoch: int, progress: Callable[[int], float] | None = None) -> LRScheduler | None:
    """A per-step scheduler over ``total_steps`` optimisation steps (``None`` for a constant lr).

    ``progress`` maps the step count to the fraction ``t/T`` of the run done (default ``min(step, T) / T``):
    a run that stops on a time budget passes the fraction of the time spent, so ``cosine`` and ``poly`` reach
    ``min_lr`` when the time is up whatever the steps cost (``onecycle`` is defined over steps only)."""
    if total_steps < 1 or steps_per_epoch < 1:
        raise ValueError(f"sched: need at least one step (total_steps={total_steps}, "
                         f"steps_per_epoch={steps_per_epoch})")
    if cfg.name == "none":
        return None
    if cfg.name == "onecycle":
        if progress is not None:
            raise ValueError("sched.name=onecycle is defined over a step count; a time budget "
                             "(train.max_time_s) needs cosine, poly, step or none")
        max_lr = [g["lr"] for g in optimizer.param_groups]
        return OneCycleLR(optimizer, max_lr=max_lr, total_steps=total_steps, pct_start=cfg.pct_start,
                          anneal_strategy=cfg.anneal, div_factor=cfg.div_factor,
                          final_div_factor=cfg.final_div_factor, cycle_momentum=False)
    base = optimizer.param_groups[0]["lr"]
    floor = cfg.min_lr / base

    def done(step: int) -> float:
        return min(1.0, max(0.0, progress(step))) if progress is not None else min(step, total_steps) / total_steps

    if cfg.name == "cosine":
        def factor(step: int) -> float:  # lr_t = min + (lr − min)·½(1 + cos(π t / T))
            return floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * done(step)))
    elif cfg.name == "step":
        def factor(step: int) -> float:  # lr·γ^⌊epoch / step_epochs⌋
            return cfg.gamma ** ((step // steps_per_epoch) // cfg.step_epochs)
    else:  # poly
        def factor(step: int) -> float:  # min + (lr − min)·(1 − t/T)^p
            return floor + (1.0 - floor) * (1.0 - done(step)) ** cfg.power
    return LambdaLR(optimizer, factor)
