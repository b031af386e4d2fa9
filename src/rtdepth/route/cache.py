"""Expert predictions summarised once per frame, so that GRPO epochs never run an expert.

For frame f and expert k the cache keeps the sufficient statistics of the squared error of a scaled prediction
over the frame's valid pixels (gt inside the dataset's depth range)::

    n = #valid,  Σ E²,  Σ E·G,  Σ G²      ⇒   RMSE(s·E)² = (s²·ΣE² − 2s·ΣE·G + ΣG²) / n

so Eq. (1) at any scale, Eq. (2)'s ``s_gt = ΣE·G / (ΣE² + ε)``, and the rank rewards by raw or by GT-scaled
RMSE all come from four numbers. Beside them the cache keeps each raw prediction's mean absolute relative error
``abs_rel = 1/n Σ |E − G| / G`` (``abs_rel [M, N]``; not a function of the four sums, so only at scale 1), for the
ranking by abs_rel (``grpo.rank_by: abs_rel``). Frames go through the router's own path: resized to the router's input size
(bilinear, antialiased when shrinking: ``models.resize_image``), embedded, each expert run at its native size and its prediction resized back to the frame's size.
Each expert's median time per frame while caching is kept too (``costs``, for the optional cost-aware
ranking of ``grpo.cost_weight``). The file (``torch.save``) records a key (experts, embedding, sources, size); a cache whose key differs is rebuilt.
"""

from __future__ import annotations

import os
import pickle
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import torch

from ..data.camera import assumed_camera
from ..models import resize_depth, resize_image
from ..utils import atomic_path
from .grpo import EPS

CACHE_VERSION = 1


@dataclass
class FrameCache:
    """Per-frame embeddings ``[M, D]``, statistics ``[M, N, 4]`` (n, ΣE², ΣEG, ΣG²), names and domains."""

    emb: torch.Tensor
    stats: torch.Tensor
    names: list[str]
    domains: list[str]
    experts: list[str]
    key: dict[str, Any] = field(default_factory=dict)
    #: median time per frame of each expert while caching (ms), or None (older caches)
    costs: list[float] | None = None
    #: ``[M, N]`` mean abs_rel of each raw prediction, or None (caches written before it existed)
    abs_rel: torch.Tensor | None = None

    def __len__(self) -> int:
        return int(self.emb.shape[0])

    @property
    def gt_scale(self) -> torch.Tensor:
        """Eq. (2) for every frame and expert, ``[M, N]``."""
        return self.stats[..., 2] / (self.stats[..., 1] + EPS)

    def rmse_at(self, scale: torch.Tensor | float) -> torch.Tensor:
        """Eq. (1) of ``scale · E`` for every frame and expert (``scale`` broadcast to ``[M, N]``)."""
        n, see, seg, sgg = self.stats.unbind(-1)
        s = torch.as_tensor(scale, dtype=self.stats.dtype)
        return torch.sqrt(torch.clamp(s * s * see - 2 * s * seg + sgg, min=0.0) / n.clamp_min(1))

    @property
    def rmse_raw(self) -> torch.Tensor:
        return self.rmse_at(1.0)

    @property
    def rmse_scaled(self) -> torch.Tensor:
        return self.rmse_at(self.gt_scale)

    def subset(self, index: torch.Tensor | Sequence[int]) -> "FrameCache":
        idx = torch.as_tensor(index, dtype=torch.long)
        return FrameCache(self.emb[idx], self.stats[idx], [self.names[i] for i in idx.tolist()],
                          [self.domains[i] for i in idx.tolist()], list(self.experts), dict(self.key), self.costs,
                          None if self.abs_rel is None else self.abs_rel[idx])

    def save(self, path: str | os.PathLike) -> None:
        with atomic_path(path) as tmp:
            torch.save({"version": CACHE_VERSION, "emb": self.emb, "stats": self.stats, "names": self.names,
                        "domains": self.domains, "experts": self.experts, "key": self.key,
                        "costs": self.costs, "abs_rel": self.abs_rel}, tmp)

    @staticmethod
    def load(path: str | os.PathLike) -> "FrameCache":
        from ..utils import load_torch_file

        d = load_torch_file(path, "route cache")
        if not isinstance(d, dict) or d.get("version") != CACHE_VERSION:
            raise ValueError(f"{path}: not a route cache of version {CACHE_VERSION}")
        return FrameCache(d["emb"], d["stats"], d["names"], d["domains"], d["experts"], d["key"], d.get("costs"),
                          d.get("abs_rel"))


def frame_stats(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """``[4]``: (n, ΣE², ΣE·G, ΣG²) of prediction and ground truth over ``valid`` (float64 sums)."""
    e, g = pred[valid].double(), gt[valid].double()
    return torch.stack([torch.tensor(float(valid.sum()), dtype=torch.float64), (e * e).sum(), (e * g).sum(),
                        (g * g).sum()])


def frame_abs_rel(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> float:
    """``1/n Σ |E − G| / G`` over ``valid`` (float64; NaN when no pixel is valid)."""
    e, g = pred[valid].double(), gt[valid].double()
    return float(((e - g).abs() / g).mean()) if e.numel() else float("nan")


def valid_pixels(gt: torch.Tensor, meta: dict[str, Any]) -> torch.Tensor:
    """gt inside the dataset's range: ``max(min_depth, 1e-3) < gt ≤ max_depth`` (finite)."""
    lo = max(float(meta.get("min_depth", 1e-3) or 1e-3), 1e-3)
    hi = float(meta.get("max_depth", float("inf")) or float("inf"))
    return torch.isfinite(gt) & (gt > lo) & (gt <= hi)


def iter_sources(sources: Sequence[Any]) -> Iterator[tuple[str, dict[str, Any]]]:
    """``(domain, sample)`` for every kept frame of every source (``SourceConfig``-like objects)."""
    from ..data.readers import load_dataset, parse_data_spec

    for src in sources:
        kind, root = parse_data_spec(src.data)
        try:
            ds = load_dataset(kind, root, split=src.split, **dict(src.options))
        except (OSError, ValueError, TypeError) as err:
            raise ValueError(f"data source {src.data!r} (split {src.split!r}): {err}") from err
        keep = list(range(getattr(src, "start", 0), len(ds), src.every))  # type: ignore[arg-type]
        if src.limit is not None:
            keep = keep[: src.limit]
        for i in keep:
            yield src.domain, ds[i]


def count_frames(sources: Sequence[Any]) -> int:
    from ..data.readers import load_dataset, parse_data_spec

    total = 0
    for src in sources:
        kind, root = parse_data_spec(src.data)
        n = len(range(getattr(src, "start", 0), len(load_dataset(kind, root, split=src.split, **dict(src.options))),
                      src.every))
        total += min(n, src.limit) if src.limit is not None else n
    return total


def sample_focals(samples: Sequence[dict[str, Any]], width: int) -> torch.Tensor:
    """Each sample's focal length at a network input ``width`` pixels wide, ``fx · width / W`` (the predict
    contract); a sample without ``K`` gets the assumed camera's (60° horizontal field of view)."""
    out = []
    for s in samples:
        W = int(s["image"].shape[-1])
        K = s.get("K")
        fx = float(K[0, 0]) if K is not None else assumed_camera().focal(W)
        out.append(fx * width / W)
    return torch.tensor(out, dtype=torch.float32)


@torch.no_grad()
def build_cache(experts: Sequence[Any], embedder: torch.nn.Module, sources: Sequence[Any],
                input_size: tuple[int, int], batch_size: int = 8, key: dict[str, Any] | None = None,
                progress: bool = True) -> FrameCache:
    """Run every expert once over every frame of ``sources``; see the module docstring."""
    from ..engine.progress import make_progress

    embs: list[torch.Tensor] = []
    stats: list[torch.Tensor] = []
    absrel: list[list[float]] = []
    names: list[str] = []
    domains: list[str] = []
    pending: list[tuple[str, dict[str, Any]]] = []
    times: list[list[float]] = [[] for _ in experts]  # ms per frame, per batch

    def flush() -> None:
        if not pending:
            return
        xs = [resize_image(s["image"][None].float(), input_size) for _, s in pending]
        x = torch.cat(xs)
        focal = sample_focals([s for _, s in pending], input_size[1])
        embs.append(embedder(x).float())
        preds = []
        for k, e in enumerate(experts):
            t0 = time.perf_counter()
            preds.append(resize_depth(e(x, focal), input_size))  # [B,1,H,W]
            times[k].append((time.perf_counter() - t0) * 1e3 / len(pending))
        for b, (domain, s) in enumerate(pending):
            gt = s["depth"].float()
            valid = valid_pixels(gt, s.get("meta", {}))
            full = [resize_depth(p[b:b + 1], tuple(gt.shape[-2:]))[0] for p in preds]
            stats.append(torch.stack([frame_stats(p, gt, valid) for p in full]))
            absrel.append([frame_abs_rel(p, gt, valid) for p in full])
            names.append(str(s.get("meta", {}).get("name", f"#{len(names)}")))
            domains.append(domain)
        pending.clear()

    total = count_frames(sources)
    with make_progress(progress) as bar:
        task = bar.add_task("route cache", total=total)
        for domain, sample in iter_sources(sources):
            pending.append((domain, sample))
            if len(pending) >= batch_size:
                n = len(pending)
                flush()
                bar.advance(task, n)
        n = len(pending)
        flush()
        bar.advance(task, n)
    if not names:
        raise ValueError("route cache: the data sources hold no frames")
    st = torch.stack(stats)
    ar = torch.tensor(absrel, dtype=torch.float64)
    empty = (st[..., 0] == 0).all(1)
    if bool(empty.any()):
        keep = (~empty).nonzero().flatten()
        st, ar = st[keep], ar[keep]
        emb = torch.cat(embs)[keep]
        names = [names[i] for i in keep.tolist()]
        domains = [domains[i] for i in keep.tolist()]
    else:
        emb = torch.cat(embs)
    costs = [float(statistics.median(t)) for t in times]
    return FrameCache(emb, st, names, domains, [getattr(e, "name", str(i)) for i, e in enumerate(experts)],
                      dict(key or {}), costs, ar)


def load_or_build(path: Path, key: dict[str, Any], build: Any) -> tuple[FrameCache, bool]:
    """The cache at ``path`` when its key equals ``key``; else ``build()`` saved there. Returns (cache, reused)."""
    if path.is_file():
        try:
            cache = FrameCache.load(path)
            if cache.key == key:
                return cache, True
        except (ValueError, RuntimeError, EOFError, KeyError, pickle.UnpicklingError):
            pass  # unreadable (torn or not a torch file) or another layout: rebuilt below
    cache = build()
    path.parent.mkdir(parents=True, exist_ok=True)
    cache.save(path)
    return cache, False
