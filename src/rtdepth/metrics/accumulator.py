"""Streaming evaluation: feed predictions image by image (or batch by batch), read the averages at the end.

``average="image"`` (the toolboxes' convention): every metric is computed per image and averaged over the
images that have at least one valid pixel; a structure metric that is undefined for an image (NaN: no
foreground, no gt edge) is averaged over the images where it is defined.

``average="dataset"``: the valid pixels of all images are pooled and every metric computed once. Each depth
metric and each structure metric except the DBEs is a function of running sums (sums of errors, counts, and
the mean/M2 of the log error, merged by Chan's formula), so nothing per pixel is stored. Alignment, when
asked, is still fitted per image (a relative model's scale differs from image to image) and the reported
``scale``/``shift`` are means over images. ``dbe_acc``/``dbe_comp`` are chamfer distances with per-image
fall-backs (θ when no edge is found) and are averaged over images in both modes, as iBims-1 does.

Images with no valid pixel are counted in ``count`` and ``n_empty``, appear in :attr:`per_image` with NaN
metrics, and are excluded from the averages.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .align import check_align
from .depth import DEPTH_KEYS, as_numpy, depth_sums, finalize_depth, merge_depth_sums, prepare_pair
from .protocols import Protocol, get_protocol
from .structure import (STRUCTURE_KEYS, StructureConfig, crop_map, finalize_structure, merge_structure_sums,
                        structure_sums)

AVERAGES = ("image", "dataset")


def _as_batch(x: Any, name: str) -> np.ndarray:
    """``[H,W]`` / ``[1,H,W]`` → ``[1,H,W]``; ``[B,1,H,W]`` → ``[B,H,W]``."""
    x = as_numpy(x, name)
    if x.ndim == 2:
        return x[None]
    if x.ndim == 3 and x.shape[0] == 1:
        return x
    if x.ndim == 4 and x.shape[1] == 1:
        return x[:, 0]
    raise ValueError(f"{name} must be [H,W], [1,H,W] or a batch [B,1,H,W], got shape {tuple(x.shape)}")


def _map_batch(x: Any, batch: int, name: str) -> np.ndarray:
    x = as_numpy(x, name)
    if x.ndim == 2:
        x = x[None]
    elif x.ndim == 4 and x.shape[1] == 1:
        x = x[:, 0]
    if x.ndim != 3 or x.shape[0] != batch:
        raise ValueError(f"{name} must be [H,W] or [B,H,W] (or [B,1,H,W]) for a batch of {batch}, "
                         f"got shape {tuple(x.shape)}")
    return x


class MetricAccumulator:
    """Accumulate depth (and optionally structure) metrics over a stream of images.

    >>> import numpy as np
    >>> acc = MetricAccumulator()
    >>> acc.update(np.full((2, 2), 2.0), np.ones((2, 2)), name="a")
    >>> acc.compute()["abs_rel"], acc.count
    (1.0, 1)
    """

    def __init__(self, protocol: str | Protocol = "none", min_depth: float | None = None,
                 max_depth: float | None = None, align: str | None = None, align_space: str = "depth",
                 structure: bool = False, average: str = "image",
                 structure_config: StructureConfig | None = None) -> None:
        if average not in AVERAGES:
            raise ValueError(f"average must be one of {list(AVERAGES)}, got {average!r}")
        check_align(align, align_space)
        self.protocol = get_protocol(protocol)
        self.protocol.limits(min_depth, max_depth)  # validate now, not at the first update
        self.min_depth, self.max_depth = min_depth, max_depth
        self.align, self.align_space = align, align_space
        self.structure = bool(structure)
        self.average = average
        self.structure_config = structure_config or StructureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every image seen."""
        self.per_image: list[dict[str, Any]] = []
        self.count = 0
        self.n_empty = 0
        self._depth_total: dict[str, float] | None = None
        self._struct_total: dict[str, float] | None = None

    @property
    def keys(self) -> tuple[str, ...]:
        """The metric names of :meth:`compute` (without the counts)."""
        keys = DEPTH_KEYS + (STRUCTURE_KEYS if self.structure else ())
        return keys + (("scale", "shift") if self.align else ())

    def update(self, pred: Any, gt: Any, instances: Any = None, name: str | Sequence[str] | None = None,
               gt_edges: Any = None) -> None:
        """Add one image (``[H,W]`` / ``[1,H,W]``) or a batch ``[B,1,H,W]``, NumPy or torch.

        ``pred`` must already be at ``gt``'s resolution. ``name`` is one name per image (default: the running
        index). ``instances`` (``[H,W]`` or ``[B,H,W]``) and ``gt_edges`` feed the structure metrics.
        """
        p, g = _as_batch(pred, "pred"), _as_batch(gt, "gt")
        if p.shape != g.shape:
            raise ValueError(f"pred shape {tuple(pred.shape)} does not match gt shape "
                             f"{tuple(gt.shape)}: resize predictions to the ground truth's resolution "
                             f"first (rtdepth.models.resize_depth)")
        batch = p.shape[0]
        names = self._names(name, batch)
        inst = None if instances is None else _map_batch(instances, batch, "instances")
        edges = None if gt_edges is None else _map_batch(gt_edges, batch, "gt_edges")
        for i in range(batch):
            self._update_one(p[i], g[i], None if inst is None else inst[i],
                             None if edges is None else edges[i], names[i])

    def _names(self, name: str | Sequence[str] | None, batch: int) -> list[str]:
        if name is None:
            return [str(self.count + i) for i in range(batch)]
        names = [name] if isinstance(name, str) else list(name)
        if len(names) != batch:
            raise ValueError(f"got {len(names)} name(s) for a batch of {batch} image(s)")
        return [str(n) for n in names]

    def _update_one(self, pred: np.ndarray, gt: np.ndarray, instances: np.ndarray | None,
                    gt_edges: np.ndarray | None, name: str) -> None:
        prep = prepare_pair(pred, gt, protocol=self.protocol, min_depth=self.min_depth, max_depth=self.max_depth,
                            align=self.align, align_space=self.align_space)
        d_sums = depth_sums(prep)
        row: dict[str, Any] = {"name": name, **finalize_depth(d_sums)}
        s_sums = None
        if self.structure:
            shape = gt.shape
            inst = None if instances is None else crop_map(instances, prep.box, shape, "instances")
            edges = None if gt_edges is None else crop_map(gt_edges, prep.box, shape, "gt_edges").astype(bool)
            s_sums = structure_sums(prep, inst, edges, self.structure_config)
            row.update(finalize_structure(s_sums))
        if self.align:
            row["scale"], row["shift"] = prep.scale, prep.shift
        self.per_image.append(row)
        self.count += 1
        if prep.n_valid == 0:
            self.n_empty += 1
            return
        self._depth_total = d_sums if self._depth_total is None else merge_depth_sums(self._depth_total, d_sums)
        if s_sums is not None:
            self._struct_total = (s_sums if self._struct_total is None
                                  else merge_structure_sums(self._struct_total, s_sums))

    def compute(self) -> dict[str, float]:
        """The averaged metrics (see the module docstring) plus ``count``, ``n_empty`` and ``n_valid``."""
        rows = [r for r in self.per_image if r["n_valid"] > 0]
        out: dict[str, float] = {}
        if self.average == "dataset" and self._depth_total is not None:
            out.update({k: v for k, v in finalize_depth(self._depth_total).items() if k != "n_valid"})
            if self.structure and self._struct_total is not None:
                pooled = finalize_structure(self._struct_total)
                out.update({k: v for k, v in pooled.items() if k not in ("dbe_acc", "dbe_comp")})
        for key in self.keys:
            if key not in out:
                out[key] = _nanmean([r[key] for r in rows])
        out = {k: out[k] for k in self.keys}
        out["count"] = self.count
        out["n_empty"] = self.n_empty
        out["n_valid"] = int(sum(r["n_valid"] for r in rows))
        return out


def _nanmean(values: list[float]) -> float:
    vals = [v for v in values if not math.isnan(v)]
    return math.fsum(vals) / len(vals) if vals else math.nan
