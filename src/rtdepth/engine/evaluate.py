"""Evaluation: run a model over a dataset and accumulate the standard and structure-aware metrics.

Each image is resized to the model's native input size, the batch is predicted, and each prediction is
resized back to its ground truth's size with :func:`rtdepth.models.resize_depth` (the one resize), then
fed to :class:`rtdepth.metrics.MetricAccumulator` (per-image metrics averaged over images by default).
The result names the protocol, the alignment and the depth range that produced its numbers.
"""

from __future__ import annotations

from typing import Any, Sequence

import torch
from torch.utils.data import DataLoader, Dataset

from ..metrics import ALIGN_METHODS, PROTOCOLS as _PROTOCOL_TABLE, MetricAccumulator
from .inference import check_tta, infer_images
from .progress import make_progress

PROTOCOLS = tuple(_PROTOCOL_TABLE)
ALIGNS = (None, *ALIGN_METHODS)


def _as_list(batch: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return list(batch)


def _first_meta(dataset: Dataset) -> dict[str, Any]:
    if len(dataset) == 0:  # type: ignore[arg-type]
        raise ValueError("evaluate: the dataset is empty")
    return dict(dataset[0].get("meta", {}))


def thing_instances(instances: torch.Tensor, meta: dict[str, Any], stuff: Sequence[str]) -> torch.Tensor:
    """Instance ids with *stuff* segments (walls, floor, road… as the dataset lists them) set to 0, so that
    the structure metrics' foreground is made of objects only. Unchanged when nothing is known of classes."""
    classes = meta.get("instance_classes") or {}
    stuff_ids = [int(i) for i, c in classes.items() if c in set(stuff)]
    if not stuff_ids:
        return instances
    out = instances.clone()
    out[torch.isin(out, torch.tensor(stuff_ids, dtype=out.dtype))] = 0
    return out


def evaluate(
    model: Any,
    dataset: Dataset,
    *,
    protocol: str = "none",
    align: str | None = None,
    align_space: str | None = None,
    structure: bool = False,
    batch_size: int = 1,
    min_depth: float | None = None,
    max_depth: float | None = None,
    average: str = "image",
    num_workers: int = 0,
    per_image: bool = False,
    progress: bool = True,
    description: str = "eval",
    tta: str | None = None,
) -> dict[str, Any]:
    """Metrics of ``model`` on ``dataset`` (contract samples of any sizes).

    Returns ``{abs_rel, sq_rel, rmse, …, [fg_d1, edge_acc, …], protocol, align, min_depth, max_depth,
    count}`` and, with ``per_image=True``, ``per_image``: one dict of metrics per image with its ``name``.
    With ``protocol="none"`` the depth range defaults to the dataset's own (``meta`` of its first sample);
    the named protocols use their presets unless ``min_depth``/``max_depth`` are given. ``align_space``
    defaults to ``"disparity"`` for models declaring ``output_kind = "relative_inverse"``, else ``"depth"``.
    ``tta="flip"``: horizontal-flip test-time augmentation (:func:`rtdepth.engine.inference.infer_images`);
    the result then carries ``tta: "flip"``.
    """
    from ..data.augment import find_stuff_classes
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {list(PROTOCOLS)}, got {protocol!r}")
    if align not in ALIGNS:
        raise ValueError(f"align must be one of {list(ALIGNS)}, got {align!r}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    tta = check_tta(tta)
    kind = getattr(model, "output_kind", "metric")
    if kind != "metric" and align is None:
        raise ValueError(f"the model predicts {kind} depth, not metres: pass align=median|lstsq|scale_shift")
    if protocol == "none":
        meta = _first_meta(dataset)
        if min_depth is None:
            min_depth = float(meta.get("min_depth", 1e-3)) or 1e-3
        if max_depth is None and meta.get("max_depth") is not None:
            max_depth = float(meta["max_depth"])
    if align_space is None:
        align_space = "disparity" if kind == "relative_inverse" else "depth"
    acc_kwargs: dict[str, Any] = dict(protocol=protocol, align=align, align_space=align_space, structure=structure,
                                      average=average)
    if min_depth is not None:
        acc_kwargs["min_depth"] = float(min_depth)
    if max_depth is not None:
        acc_kwargs["max_depth"] = float(max_depth)
    acc = MetricAccumulator(**acc_kwargs)
    stuff = find_stuff_classes(dataset) if structure else ()

    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                        collate_fn=_as_list)
    with make_progress(progress) as bar:
        task = bar.add_task(description, total=len(dataset))  # type: ignore[arg-type]
        for samples in loader:
            fx = [float(s["K"][0, 0]) if s.get("K") is not None else None for s in samples]
            preds = infer_images(model, [s["image"] for s in samples], fx=fx, tta=tta)
            for s, pred in zip(samples, preds):
                gt = s["depth"]
                ins = s.get("instances")
                if ins is not None and stuff:
                    ins = thing_instances(ins, s.get("meta", {}), stuff)
                acc.update(pred[None], gt[None].float(), instances=None if ins is None else ins[None],
                           name=str(s.get("meta", {}).get("name", f"#{acc.count}")))
            bar.advance(task, len(samples))
    if acc.count == acc.n_empty:
        raise ValueError(f"evaluate: none of the {acc.count} images has valid ground truth under protocol "
                         f"{protocol!r} (depth range {acc_kwargs.get('min_depth')}–{acc_kwargs.get('max_depth')} m)")
    result: dict[str, Any] = dict(acc.compute())
    result.update(protocol=protocol, align=align, align_space=align_space if align else None,
                  min_depth=acc_kwargs.get("min_depth"), max_depth=acc_kwargs.get("max_depth"), count=int(acc.count))
    if tta is not None:
        result["tta"] = tta
    if per_image:
        result["per_image"] = [dict(r) for r in acc.per_image]
    return result
