"""Training data for the engine: bring samples to the training size, batch them, build the datasets.

:class:`FitDataset` resizes or randomly crops every sample to the training size ``(H, W)``. Its random
crop is drawn from a generator keyed by ``(seed, epoch, index)`` (``set_epoch`` is forwarded to the
wrapped dataset, e.g. the augmentation), so an item is a pure function of those three numbers: a resumed
run and any number of DataLoader workers see exactly the same samples.

Resizing (bilinear image, nearest depth and instances) maps pixel centres, so the intrinsics become
``fx' = fx·sx``, ``cx' = (cx + ½)·sx − ½`` (likewise y); cropping at ``(x0, y0)`` shifts ``cx' = cx − x0``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import ConcatDataset, Dataset

from ..data.sample import crop_sample, sample_name
from ..utils import parse_size
from .config import DataConfig, MixConfig, SyntheticConfig

__all__ = ["FitDataset", "MixedDataset", "WithoutGroundTruth", "build_train_dataset", "collate_samples", "crop_sample", "fit_train_dataset",
           "open_mix", "open_split", "prepare_data", "resize_sample", "valid_mask"]

STACK_KEYS = ("image", "depth", "instances", "K", "pose")


def resize_sample(sample: dict[str, Any], size: tuple[int, int]) -> dict[str, Any]:
    """Resize a contract sample to ``size = (H, W)``: image bilinear, depth and instances nearest, K scaled."""
    if len(size) != 2 or int(size[0]) <= 0 or int(size[1]) <= 0:
        raise ValueError(f"resize_sample: size must be (H, W) with positive sides, got {size}")
    H, W = sample["image"].shape[-2:]
    h, w = size = (int(size[0]), int(size[1]))
    if (H, W) == (h, w):
        return dict(sample)
    out = dict(sample)
    out["image"] = F.interpolate(sample["image"][None], size=size, mode="bilinear", align_corners=False,
                                 antialias=h < H or w < W)[0].clamp_(0.0, 1.0)
    out["depth"] = F.interpolate(sample["depth"][None], size=size, mode="nearest-exact")[0]
    if "instances" in sample:
        ins = sample["instances"][None, None].float()
        out["instances"] = F.interpolate(ins, size=size, mode="nearest-exact")[0, 0].to(torch.int32)
    if "K" in sample:
        sx, sy = w / W, h / H
        K = sample["K"].clone()
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        out["K"] = K
    return out


class FitDataset(Dataset):
    """Wrap ``base`` so that every item has spatial size ``size = (H, W)`` (``mode`` ``"resize"`` or ``"crop"``)."""

    def __init__(self, base: Dataset, size: tuple[int, int], mode: str = "resize", seed: int = 0) -> None:
        if mode not in ("resize", "crop"):
            raise ValueError(f"FitDataset mode must be 'resize' or 'crop', got {mode!r}")
        if len(size) != 2 or min(size) <= 0:
            raise ValueError(f"FitDataset size must be (H, W) with positive sides, got {size}")
        self.base, self.size, self.mode, self.seed = base, (int(size[0]), int(size[1])), mode, int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)
        if hasattr(self.base, "set_epoch"):
            self.base.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> dict[str, Any]:
        sample = self.base[index]
        if self.mode == "resize":
            return resize_sample(sample, self.size)
        H, W = sample["image"].shape[-2:]
        h, w = self.size
        if h > H or w > W:
            raise ValueError(f"sample {sample_name(sample)!r}: image {W}x{H} is smaller than the crop {w}x{h} "
                             f"(data.size); use data.fit=resize or a smaller data.size")
        rng = np.random.default_rng([self.seed, self.epoch, int(index)])
        top = int(rng.integers(0, H - h + 1))
        left = int(rng.integers(0, W - w + 1))
        return crop_sample(sample, top, left, self.size)


def collate_samples(batch: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Stack the tensor fields of contract samples; ``meta`` stays a list of dicts (their keys may differ)."""
    if not batch:
        raise ValueError("collate_samples: empty batch")
    out: dict[str, Any] = {}
    for key in STACK_KEYS:
        present = [key in s for s in batch]
        if not any(present):
            continue
        if not all(present):
            continue  # optional field missing in some samples: leave it out of the batch
        shapes = {tuple(s[key].shape) for s in batch}
        if len(shapes) > 1:
            names = [sample_name(s) for s in batch]
            raise ValueError(f"cannot batch {key!r} of different shapes {sorted(shapes)} (samples {names}); "
                             f"set data.size so that training samples share one size")
        out[key] = torch.stack([s[key] for s in batch])
    out["meta"] = [dict(s.get("meta", {})) for s in batch]
    return out


def valid_mask(depth: torch.Tensor, meta: Sequence[dict[str, Any]]) -> torch.Tensor:
    """Pixels with ground truth: ``min_depth ≤ d ≤ max_depth`` of each sample's dataset (and ``d > 0``)."""
    if depth.ndim != 4 or depth.shape[0] != len(meta):
        raise ValueError(f"valid_mask: depth must be [B,1,H,W] with one meta dict per sample, got depth "
                         f"{tuple(depth.shape)} and {len(meta)} meta dict(s)")
    lo = torch.tensor([float(m.get("min_depth", 0.0)) for m in meta], device=depth.device).view(-1, 1, 1, 1)
    hi = torch.tensor([float(m.get("max_depth", float("inf"))) for m in meta], device=depth.device).view(-1, 1, 1, 1)
    return (depth > 0) & (depth >= lo) & (depth <= hi)


# --- building datasets from a config -----------------------------------------------------------------
def _render(root: Path, syn: SyntheticConfig, progress: bool) -> None:
    from ..data.synthetic import render_dataset

    render_dataset(root, scene=syn.scene, sequences=syn.sequences, frames=syn.frames, size=parse_size(syn.size),
                   seed=syn.seed, split=syn.split, progress=progress, world=syn.world, rich_parts=syn.rich_parts,
                   floor_views=syn.floor_views)


def prepare_data(cfg: DataConfig, progress: bool = False) -> None:
    """Render each synthetic dataset (``cfg.root`` and every ``cfg.mix`` root) that does not exist yet."""
    sources: list[tuple[str, str, SyntheticConfig | None]] = [("data", cfg.root, cfg.synthetic)]
    sources += [(f"data.mix[{i}]", m.root, m.synthetic) for i, m in enumerate(cfg.mix)]
    for key, root_text, syn in sources:
        root = Path(root_text)
        if root.exists():
            continue
        if syn is None:
            raise FileNotFoundError(f"{key}.root: {root} does not exist (and no {key}.synthetic block to render it)")
        _render(root, syn, progress)


def open_split(cfg: DataConfig, split: str | None) -> Dataset:
    """``load_dataset(cfg.kind, cfg.root, split, **cfg.options)`` with an error naming the config keys."""
    from ..data import load_dataset

    try:
        return load_dataset(cfg.kind, cfg.root, split=split, **cfg.options)
    except TypeError as err:
        raise ValueError(f"data.options {cfg.options} do not fit the {cfg.kind!r} reader: {err}") from err


class WithoutGroundTruth(Dataset):
    """``base`` with every depth pixel set to 0 (invalid): RGB frames a run learns from its teacher only
    (``data.mix[i].ground_truth: false``, :mod:`rtdepth.engine.distill`); ``set_epoch`` is forwarded."""

    def __init__(self, base: Dataset) -> None:
        self.base = base

    def set_epoch(self, epoch: int) -> None:
        if hasattr(self.base, "set_epoch"):
            self.base.set_epoch(epoch)

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> dict[str, Any]:
        sample = dict(self.base[index])
        sample["depth"] = torch.zeros_like(sample["depth"])
        sample["meta"] = {**sample.get("meta", {}), "ground_truth": False}
        return sample


class MixedDataset(ConcatDataset):
    """Concatenated training sources that forward ``set_epoch`` to each (their augmentation and crops)."""

    def set_epoch(self, epoch: int) -> None:
        for ds in self.datasets:
            if hasattr(ds, "set_epoch"):
                ds.set_epoch(epoch)


def fit_train_dataset(ds: Dataset, cfg: DataConfig, size: tuple[int, int], seed: int) -> Dataset:
    """A dataset of contract samples augmented as ``cfg.augment`` says and fitted to ``size = (H, W)``."""
    if cfg.augment:
        from ..data.augment import AugmentedDataset

        try:
            ds = AugmentedDataset(ds, recipe=cfg.augment, mode=cfg.augment_mode, p=cfg.augment_p, seed=seed,
                                  **cfg.augment_options)
        except (TypeError, ValueError) as err:
            raise ValueError(f"data.augment / data.augment_options: {err}") from err
    return FitDataset(ds, size, mode=cfg.fit, seed=seed)


def open_mix(mix: MixConfig, key: str) -> Dataset:
    """``load_dataset(mix.kind, mix.root, mix.split, **mix.options)`` with an error naming ``key``."""
    from ..data import load_dataset

    try:
        ds = load_dataset(mix.kind, mix.root, split=mix.split, **mix.options)
    except TypeError as err:
        raise ValueError(f"{key}.options {mix.options} do not fit the {mix.kind!r} reader: {err}") from err
    if len(ds) == 0:  # type: ignore[arg-type]
        raise ValueError(f"{key}: split {mix.split!r} of {mix.root} is empty")
    return ds


def build_train_dataset(cfg: DataConfig, size: tuple[int, int], seed: int) -> Dataset:
    """The training split (and every ``cfg.mix`` source), augmented (``cfg.augment``), fitted to ``size = (H, W)``.

    Each source keeps its own samples' intrinsics and depth range (``meta``), so the canonical-camera
    transform and the valid mask apply per sample; a source with ``repeat = r`` appears r times per epoch, one
    with ``ground_truth: false`` without its depth (:class:`WithoutGroundTruth`).
    """
    ds: Dataset = open_split(cfg, cfg.train_split)
    if len(ds) == 0:  # type: ignore[arg-type]
        raise ValueError(f"data: split {cfg.train_split!r} of {cfg.root} is empty")
    main = fit_train_dataset(ds, cfg, size, seed)
    if not cfg.mix:
        return main
    parts: list[Dataset] = [main]
    for i, mix in enumerate(cfg.mix):
        part = fit_train_dataset(open_mix(mix, f"data.mix[{i}]"), cfg, size, seed + 1 + i)
        if not mix.ground_truth:
            part = WithoutGroundTruth(part)
        parts += [part] * mix.repeat
    return MixedDataset(parts)
