"""Fine-tuning a compressed model: one record (:class:`Finetune`) and one loop (:func:`finetune_model`).

The record says what to train on and how long: ``data`` (a ``"KIND:ROOT"`` spec, opened with ``split``, or a
dataset of contract samples), ``epochs`` (passes over it; or ``steps`` optimiser steps when given), Adam at
``lr``, batch ``batch_size``, loss ``loss`` (:mod:`rtdepth.losses`). ``compress``, ``magnitude_prune`` and
``structured_prune`` take it; the RMS search's ``compression.finetune`` section is its YAML form.

Fine-tuning is the engine's training loop (:class:`rtdepth.engine.trainer.Trainer`) over the given model and
dataset, with no run folder; magnitude pruning adds a :class:`KeepPruned` callback that zeroes the pruned
weights' gradients after the backward pass and the weights after each optimiser step, so the sparsity
pattern survives the updates.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import torch
from torch import nn

from ..engine.config import DataConfig, LossConfig, OptimConfig, RunConfig, TrainConfig
from ..engine.trainer import Trainer, TrainCallback


@dataclass
class Finetune:
    """What to fine-tune on between pruning steps, and for how long (see the module docstring)."""

    data: Any
    epochs: float = 1.0
    lr: float = 1e-4
    batch_size: int = 4
    loss: str = "sig"
    split: str | None = None
    steps: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.epochs >= 0:
            raise ValueError(f"fine-tuning epochs must be >= 0, got {self.epochs}")
        if self.steps is not None and (int(self.steps) != self.steps or self.steps < 0):
            raise ValueError(f"fine-tuning steps must be an integer >= 0, got {self.steps!r}")
        if self.batch_size < 1:
            raise ValueError(f"fine-tuning batch_size must be >= 1, got {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"fine-tuning lr must be > 0, got {self.lr}")
        self._opened: tuple[Any, str] | None = None

    def open(self) -> tuple[Any, str]:
        """``(dataset, description)``, opened once."""
        if self._opened is None:
            self._opened = open_data(self.data, self.split, "fine-tuning")
        return self._opened

    def total_steps(self) -> int:
        """``steps`` if given, else ``ceil(epochs · N / batch)`` over the dataset's N samples."""
        if self.steps is not None:
            return int(self.steps)
        ds, _ = self.open()
        return math.ceil(self.epochs * len(ds) / min(self.batch_size, len(ds)))

    def describe(self) -> dict[str, Any]:
        """The record as stored in an artifact's report."""
        return {"data": self.open()[1], "steps": self.total_steps(), "lr": self.lr, "batch_size": self.batch_size,
                "loss": self.loss}


def open_data(data: Any, split: str | None, what: str) -> tuple[Any, str]:
    """``(dataset, description)`` from a ``"KIND:ROOT"`` spec or a dataset; ``split`` follows
    :func:`rtdepth.data.readers.resolve_split` (``None``/``""``: the whole dataset; a dataset without splits is
    used whole, said in the description) — the rule of ``eval --split``. Errors name ``what`` the data is for."""
    if isinstance(data, (str, os.PathLike)):
        from ..data.readers import load_dataset, parse_data_spec, resolve_split

        kind, root = parse_data_spec(str(data))
        try:
            used, notice = resolve_split(kind, root, split)  # the rule of eval --split: '' is the whole dataset
            ds = load_dataset(kind, root, split=used)
        except (FileNotFoundError, ValueError, KeyError) as err:
            raise ValueError(f"{what} data {data!r}: {err}") from err
        desc = f"{kind}:{root}" + (f" [{used}]" if used else "") + (f" ({notice})" if notice else "")
    else:
        if not hasattr(data, "__len__") or not hasattr(data, "__getitem__"):
            raise TypeError(f"{what} data must be a 'KIND:ROOT' spec or a dataset, got {type(data).__name__}")
        ds, desc = data, f"{type(data).__name__} ({len(data)} samples)"
    if len(ds) == 0:
        raise ValueError(f"{what} data {desc}: the dataset is empty")
    return ds, desc


class KeepPruned(TrainCallback):
    """Hold magnitude pruning's masks fixed: ``g ← g·m`` after backward, ``w ← w·m`` after the step."""

    def __init__(self, masked: Sequence[tuple[torch.Tensor, torch.Tensor]]) -> None:
        self.masked = list(masked)

    def after_backward(self, trainer: Trainer) -> None:
        for w, m in self.masked:
            if w.grad is not None:
                w.grad.masked_fill_(~m, 0.0)

    def after_step(self, trainer: Trainer) -> None:
        with torch.no_grad():
            for w, m in self.masked:
                w.masked_fill_(~m, 0.0)


def finetune_config(spec: Finetune, steps: int, n_samples: int, device: torch.device, *,
                    seed_offset: int = 0) -> RunConfig:
    """The training config of one fine-tune: Adam at ``spec.lr``, ``steps`` steps of ``spec.batch_size``
    (at most the dataset's size), ``spec.loss`` (SigLoss without its warm-up), no validation, no files."""
    loss_options = {"warm_up": False} if spec.loss == "sig" else {}
    return RunConfig(
        data=DataConfig(train_split=None, val_split=None, fit="resize"),
        loss=LossConfig(name=spec.loss, options=loss_options),
        optim=OptimConfig(name="adam", lr=spec.lr, amsgrad=False),
        train=TrainConfig(max_steps=steps, batch_size=min(spec.batch_size, n_samples), num_workers=0,
                          seed=spec.seed * 1000 + seed_offset, device=str(device), tensorboard=False,
                          save_last=False, val_at_start=False, log_every=max(1, steps)))


def finetune_model(model: nn.Module, spec: Finetune, steps: int, *,
                   masks: Mapping[str, torch.Tensor] | None = None,
                   weights: Mapping[str, torch.Tensor] | None = None, progress: bool = False,
                   seed_offset: int = 0) -> list[float]:
    """Train ``model`` for ``steps`` optimiser steps on ``spec``'s data with the engine's :class:`Trainer`.
    With ``masks``, pruned weights (``weights[name]``) stay zero (:class:`KeepPruned`). Returns the step
    losses."""
    if steps <= 0:
        return []
    dataset, _ = spec.open()
    device = next(model.parameters()).device
    masked = [(weights[n], m.to(device)) for n, m in masks.items()] if masks is not None and weights else []
    cfg = finetune_config(spec, steps, len(dataset), device, seed_offset=seed_offset)
    was_training = model.training
    try:
        trainer = Trainer(cfg, model=model, train_set=dataset, callbacks=[KeepPruned(masked)] if masked else [],
                          files=False, progress=progress, verbose=False)
        trainer.train()
    except FloatingPointError as err:
        raise FloatingPointError(f"fine-tuning: {err}") from err
    finally:
        model.train(was_training)
    return trainer.step_losses


__all__ = ["Finetune", "KeepPruned", "finetune_config", "finetune_model", "open_data"]
