"""Fine-tuning a compressed model: one record (:class:`Finetune`) and one loop (:func:`finetune_model`).

The record says what to train on and how long: ``data`` (a ``"KIND:ROOT"`` spec, opened with ``split``, or a
dataset of contract samples), ``epochs`` (passes over it; or ``steps`` optimiser steps when given), Adam at
``lr``, batch ``batch_size``, loss ``loss`` (:mod:`rtdepth.losses`). ``compress``, ``magnitude_prune`` and
``structured_prune`` take it; the RMS search's ``compression.finetune`` section is its YAML form.

The loop trains an existing model (pruned in place, so not the engine's ``Trainer``, which builds its model
from a config) for a number of steps with the masks of magnitude pruning held fixed: pruned weights and
their gradients are zeroed at every step, so the sparsity pattern survives.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

import torch
from torch import nn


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


def finetune_model(model: nn.Module, spec: Finetune, steps: int, *,
                   masks: Mapping[str, torch.Tensor] | None = None,
                   weights: Mapping[str, torch.Tensor] | None = None, progress: bool = False,
                   description: str = "fine-tune", seed_offset: int = 0) -> list[float]:
    """Train ``model`` for ``steps`` optimiser steps on ``spec``'s data. With ``masks``, pruned weights
    (``weights[name]``) and their gradients are zeroed at every step, so the sparsity pattern stays fixed.
    Returns the step losses."""
    from torch.utils.data import DataLoader

    from ..engine.data import FitDataset, collate_samples, valid_mask
    from ..engine.progress import make_progress
    from ..losses import create_loss

    if steps <= 0:
        return []
    dataset, _ = spec.open()
    loss_opts = {"warm_up": False} if spec.loss == "sig" else {}
    loss_fn = create_loss(spec.loss, **loss_opts)
    data = FitDataset(dataset, tuple(model.input_size), mode="resize", seed=spec.seed)
    gen = torch.Generator().manual_seed(spec.seed * 1000 + seed_offset)
    loader = DataLoader(data, batch_size=min(spec.batch_size, len(data)), shuffle=True, drop_last=True,
                        collate_fn=collate_samples, generator=gen)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=spec.lr)
    device = next(model.parameters()).device
    masked = [(weights[n], m.to(device)) for n, m in masks.items()] if masks is not None and weights else []
    was_training = model.training
    model.train()
    losses: list[float] = []
    try:
        with make_progress(progress) as bar:
            task = bar.add_task(description, total=steps)
            it = iter(loader)
            for _ in range(steps):
                try:
                    batch = next(it)
                except StopIteration:
                    it = iter(loader)
                    batch = next(it)
                image = batch["image"].to(device)
                depth = batch["depth"].to(device)
                loss = loss_fn(model(image), depth, valid_mask(depth, batch["meta"]))
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"fine-tuning: non-finite loss {float(loss)} (lower the lr)")
                opt.zero_grad(set_to_none=True)
                loss.backward()
                for w, m in masked:
                    if w.grad is not None:
                        w.grad.masked_fill_(~m, 0.0)
                opt.step()
                with torch.no_grad():
                    for w, m in masked:
                        w.masked_fill_(~m, 0.0)
                losses.append(float(loss.detach()))
                bar.advance(task)
    finally:
        model.train(was_training)
    return losses


__all__ = ["Finetune", "finetune_model", "open_data"]
