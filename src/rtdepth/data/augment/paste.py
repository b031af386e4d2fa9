"""The RMS paper's **Mask** and **Mask-Scale** augmentations: paste segmented objects, with their depth.

Mask (RMS paper, Table 1, Fig. 1a): objects are segmented out of another image of the dataset and
*superimposed* onto the target image; "the depth map information is masked in the depth map exactly as the
masked object's depth information and location". So by default a pasted object **overwrites** image,
depth and instances where it lands (it is in front: the paper's cut and paste). The paper says nothing
about occlusion; ``respect_occlusion=True`` writes only the pixels where the pasted depth is nearer than
the target's (or where the target's depth is invalid), so that a pasted object may be hidden behind a
nearer part of the target scene.

Mask-Scale (Table 1, Fig. 1b): the same, with the object resized by ``s`` and its depth "adjusted inversely
proportional to the scale ratio": ``depth' = depth / s`` (an object made ``s`` times larger is ``s`` times
nearer, so its physical size is kept under the target's intrinsics). The object is scaled about its
bounding-box centre; if the scaled box would leave the frame it is shifted (not clipped) to lie inside,
and ``s`` is reduced to the largest value that fits when the box is larger than the frame. Mask, depth and
instance id are resampled with nearest sampling (so the pasted depth holds only source values / s); the
image bilinearly.

Which objects are pasted ("things", not "stuff"): every instance id ``k ≠ 0`` of the source whose class
(``meta['instance_classes'][k]``, int or str keys) is not in ``stuff`` (compared case-insensitively), that
covers at least ``min_area`` pixels and has at least one valid depth pixel. Ids without a class entry count
as things. ``max_objects=None`` pastes all of them; otherwise a random subset of ``min(max_objects, n)``.
Pasted objects get new ids above every id of the target (instances and ``instance_classes``), their class is
carried into ``meta['instance_classes']``, and objects are drawn farthest first so that nearer pasted objects
cover farther ones. Target ids that end up entirely covered are dropped from ``instance_classes``.
"""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import cv2
import numpy as np
import torch

from ._common import (
    RngLike,
    Sample,
    add_note,
    as_rng,
    check_range,
    check_same_size,
    check_sample,
    class_of,
    copy_sample,
    warp_planes,
    key_like,
    next_free_id,
    present_ids,
    prune_classes,
)


def thing_ids(sample: Sample, stuff: Iterable[str] = (), min_area: int = 1) -> list[int]:
    """Ids of the "thing" objects of ``sample`` that can be pasted (rules in the module docstring)."""
    check_sample(sample, "thing_ids", need_instances=True)
    stuff_set = {str(c).lower() for c in stuff}
    ins = sample["instances"].numpy()
    valid = sample["depth"][0].numpy() > 0
    ids, counts = present_ids(ins, return_counts=True)
    out = []
    for k, n in zip(ids.tolist(), counts.tolist()):
        if k == 0 or n < min_area:
            continue
        cls = class_of(sample["meta"], k)
        if cls is not None and str(cls).lower() in stuff_set:
            continue
        if not valid[ins == k].any():
            continue
        out.append(int(k))
    return out


def _placement(
    box: tuple[int, int, int, int], s: float, H: int, W: int
) -> tuple[np.ndarray, float, tuple[slice, slice]]:
    """Forward 2×3 map that scales the box ``(y0, y1, x0, x1)`` (inclusive) by ``s`` about its centre and
    shifts it to lie inside the ``H×W`` frame; returns ``(M, s_used, (rows, cols))`` with the slices of the
    target pixels the scaled box can touch."""
    y0, y1, x0, x1 = box
    h, w = y1 - y0 + 1, x1 - x0 + 1
    s = min(s, H / h, W / w)  # a box larger than the frame cannot be kept inside: shrink to fit
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    hw, hh = s * w / 2.0, s * h / 2.0
    # the box footprint [c − half, c + half] must lie within [−0.5, size − 0.5]
    tcx = min(max(cx, -0.5 + hw), W - 0.5 - hw)
    tcy = min(max(cy, -0.5 + hh), H - 0.5 - hh)
    M = np.array([[s, 0.0, tcx - s * cx], [0.0, s, tcy - s * cy]])
    rows = slice(max(0, math.floor(tcy - hh)), min(H, math.ceil(tcy + hh) + 1))
    cols = slice(max(0, math.floor(tcx - hw)), min(W, math.ceil(tcx + hw) + 1))
    return M, s, (rows, cols)


def paste_objects(
    dst: Sample,
    src: Sample,
    ids: Sequence[int],
    scale: float | Sequence[float] = 1.0,
    *,
    respect_occlusion: bool = False,
) -> Sample:
    """Paste the objects ``ids`` of ``src`` (with their image and depth) onto ``dst``.

    ``scale`` is one factor for all objects or one per id: with ``s = 1`` the object lands at the same
    place with its exact pixels and depth; otherwise it is resized by ``s`` about its bbox centre, kept in
    the frame, and its depth divided by ``s``. ``dst``'s instances (if any) get new ids for the pasted
    objects; ``src`` must have instances. Neither input is modified.
    """
    H, W = check_sample(dst, "paste_objects (dst)")
    check_sample(src, "paste_objects (src)", need_instances=True)
    check_same_size(dst, src, "paste_objects")
    ids = [int(i) for i in ids]
    scales = [float(scale)] * len(ids) if np.isscalar(scale) else [float(v) for v in scale]  # type: ignore[arg-type]
    if len(scales) != len(ids):
        raise ValueError(f"paste_objects: got {len(scales)} scales for {len(ids)} ids")
    if not all(math.isfinite(s) and s > 0 for s in scales):
        raise ValueError(f"paste_objects: scales must be positive and finite, got {scales}")
    src_ins = src["instances"].numpy()
    present = set(present_ids(src_ins).tolist())
    missing = [i for i in ids if i == 0 or i not in present]
    if missing:
        raise ValueError(
            f"paste_objects: ids {missing} are not objects of source {src['meta'].get('name', '?')!r} "
            f"(present: {sorted(present - {0})})"
        )

    out = copy_sample(dst)
    image = dst["image"].clone()
    depth = dst["depth"][0].clone()
    has_ins = "instances" in dst
    ins = dst["instances"].clone() if has_ins else None
    src_dep = src["depth"][0].numpy()

    # resample every object into its window of the target frame, then composite farthest first
    layers = []
    for k, (obj, s) in enumerate(zip(ids, scales)):
        m = src_ins == obj
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        box = (int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1]))
        if s == 1.0:
            s_used, roi = 1.0, (slice(box[0], box[1] + 1), slice(box[2], box[3] + 1))
            m_w, d_w, img_w = m[roi], src_dep[roi], src["image"][(slice(None), *roi)]
        else:
            M, s_used, roi = _placement(box, s, H, W)
            M[:, 2] -= (roi[1].start, roi[0].start)  # into window coordinates
            size = (roi[0].stop - roi[0].start, roi[1].stop - roi[1].start)
            m_w = warp_planes(torch.from_numpy(m.view(np.uint8))[None], M, size, cv2.INTER_NEAREST)[0].numpy() > 0
            d_w = warp_planes(src["depth"], M, size, cv2.INTER_NEAREST)[0].numpy() / np.float32(s_used)
            img_w = warp_planes(src["image"], M, size, cv2.INTER_LINEAR).clamp_(0.0, 1.0)
        dv = d_w[m_w]
        dv = dv[dv > 0]
        order_depth = float(np.median(dv)) if dv.size else math.inf
        layers.append((order_depth, k, obj, s_used, roi, m_w, d_w, img_w))

    first_new = next_free_id(dst)
    classes = out["meta"].get("instance_classes")
    notes = []
    for order_depth, k, obj, s_used, roi, m_w, d_w, img_w in sorted(layers, key=lambda t: (-t[0], t[1])):
        write = torch.from_numpy(np.ascontiguousarray(m_w))
        d_t = torch.from_numpy(np.ascontiguousarray(d_w, dtype=np.float32))
        dwin = depth[roi]  # views into the output tensors
        if respect_occlusion:
            write = write & (d_t > 0) & ((dwin == 0) | (d_t < dwin))
        image[(slice(None), *roi)][:, write] = img_w[:, write]
        dwin[write] = d_t[write]
        new_id = first_new + k
        if has_ins:
            ins[roi][write] = new_id
            cls = class_of(src["meta"], obj)
            if cls is not None:
                if classes is None:
                    classes = out["meta"]["instance_classes"] = {}
                classes[key_like(dst["meta"], new_id, src["meta"])] = cls
        notes.append(f"{obj}->{new_id}" + (f"@{s_used:.3f}" if s_used != 1.0 else ""))

    out["image"] = image
    out["depth"] = depth[None]
    if has_ins:
        out["instances"] = ins
        prune_classes(out["meta"], dst["instances"].numpy(), ins.numpy())
    add_note(out, f"paste(src={src['meta'].get('name', '?')};{','.join(notes)})")
    return out


def _choose(ids: list[int], max_objects: int | None, rng: np.random.Generator) -> list[int]:
    if max_objects is None or max_objects >= len(ids):
        return ids
    if max_objects < 0:
        raise ValueError(f"max_objects must be >= 0 or None, got {max_objects}")
    return sorted(int(i) for i in rng.choice(ids, size=max_objects, replace=False))


def mask(
    dst: Sample,
    src: Sample,
    rng: RngLike = None,
    *,
    stuff: Iterable[str] = (),
    max_objects: int | None = None,
    min_area: int = 1,
    respect_occlusion: bool = False,
) -> Sample:
    """RMS **Mask**: paste the thing objects of ``src`` onto ``dst`` at the same place, with their depth."""
    ids = _choose(thing_ids(src, stuff, min_area), max_objects, as_rng(rng))
    return paste_objects(dst, src, ids, 1.0, respect_occlusion=respect_occlusion)


def mask_scale(
    dst: Sample,
    src: Sample,
    rng: RngLike = None,
    *,
    scale_range: tuple[float, float] = (0.5, 1.5),
    stuff: Iterable[str] = (),
    max_objects: int | None = None,
    min_area: int = 1,
    respect_occlusion: bool = False,
) -> Sample:
    """RMS **Mask-Scale**: as :func:`mask`, each object resized by its own ``s ~ U(scale_range)``, depth / s.

    The paper gives no range; the default ``(0.5, 1.5)`` halves to enlarges by half.
    """
    lo, hi = check_range(scale_range, "mask_scale: scale_range", low=1e-3)
    g = as_rng(rng)
    ids = _choose(thing_ids(src, stuff, min_area), max_objects, g)
    scales = g.uniform(lo, hi, size=len(ids)).tolist()
    return paste_objects(dst, src, ids, scales, respect_occlusion=respect_occlusion)


__all__ = ["mask", "mask_scale", "paste_objects", "thing_ids"]
