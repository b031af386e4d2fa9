"""Where the Mask augmentations get their objects when a dataset has no instance masks.

Three sources, in this order (:func:`ensure_instances`):

1. the sample's own ``instances``;
2. a folder of masks, ``mask_dir/NAME.png`` (``NAME`` = ``meta['name']``), single-channel uint8 or uint16
   ids, 0 = background (e.g. from an off-the-shelf instance segmenter run beforehand);
3. object proposals from depth discontinuities (:func:`depth_proposals`):

   a. **edges**: with ``ℓ = log depth``, two 4-neighbours ``p, q`` that are both valid and differ by
      ``|ℓ_p − ℓ_q| > log(1 + jump)`` (a relative depth jump larger than ``jump``, default 10 %) are both
      marked as edge pixels; a valid pixel next to an invalid one is an edge pixel too;
   b. **regions**: 4-connected components of the valid non-edge pixels;
   c. **nearer than the surroundings**: a component is kept if its area lies in
      ``[min_area, max_area]`` (fractions of the image) and the median depth of its surroundings (valid
      pixels at Chebyshev distance 2 … ``margin`` from it, i.e. beyond its own one-pixel edge band) is
      larger than ``(1 + jump)`` × its own median depth;
   d. **edge band**: the component's one-pixel edge band is given back to it: an edge pixel joins when its
      depth is within the ``jump`` of a 4-neighbour in the component (two growth steps: the band's sides,
      then its corners).

   Limits: an object that touches its support without a depth jump (a box standing on a floor) merges
   with the support into one component, which is then usually rejected (too large or not nearer); thin
   objects narrower than about three pixels vanish in the edge band.

Which of the objects are "stuff" (walls, floor, road…) is read from the dataset's ``dataset.json``
(``"stuff": [...]``, :func:`read_stuff_classes`); proposals and mask-folder ids have no class and count as
things.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from ..io import DataError, read_id_png
from ..readers.common import read_json
from ._common import Sample, add_note, check_sample, copy_sample


def _depth_2d(depth: Any) -> np.ndarray:
    d = depth.detach().cpu().numpy() if isinstance(depth, torch.Tensor) else np.asarray(depth)
    if d.ndim == 3 and d.shape[0] == 1:
        d = d[0]
    if d.ndim != 2:
        raise ValueError(f"depth_proposals: depth must be [H,W] or [1,H,W], got shape {tuple(d.shape)}")
    d = d.astype(np.float64)
    return np.where(np.isfinite(d) & (d > 0), d, 0.0)


def depth_jumps(depth: Any, jump: float = 0.1) -> np.ndarray:
    """Boolean ``[H,W]`` map of pixels on a relative depth jump ``> jump`` (or next to invalid depth): a
    neighbour pair with ``|log d_a − log d_b| > log(1 + jump)`` marks both pixels. (Not the iBims-1 Canny edges
    of :func:`rtdepth.metrics.depth_edges`, which the structure metrics use.)"""
    if not (math.isfinite(jump) and jump > 0):
        raise ValueError(f"depth_jumps: jump must be a positive number, got {jump}")
    d = _depth_2d(depth)
    valid = d > 0
    logd = np.log(np.where(valid, d, 1.0))
    thr = math.log1p(jump)
    edge = np.zeros(d.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        a[axis], b[axis] = slice(None, -1), slice(1, None)
        va, vb = valid[tuple(a)], valid[tuple(b)]
        big = (va & vb & (np.abs(logd[tuple(a)] - logd[tuple(b)]) > thr)) | (va != vb)
        edge[tuple(a)] |= big & va
        edge[tuple(b)] |= big & vb
    return edge


def _grow(region: np.ndarray, candidates: np.ndarray, logd: np.ndarray, thr: float) -> np.ndarray:
    """Candidate pixels with a 4-neighbour in ``region`` whose log depth is within ``thr`` of theirs."""
    add = np.zeros_like(region)
    for axis in (0, 1):
        for shift in (1, -1):
            nb_in = np.zeros_like(region)
            nb_log = np.zeros_like(logd)
            src = [slice(None), slice(None)]
            dst = [slice(None), slice(None)]
            src[axis] = slice(1, None) if shift == 1 else slice(None, -1)
            dst[axis] = slice(None, -1) if shift == 1 else slice(1, None)
            nb_in[tuple(dst)] = region[tuple(src)]
            nb_log[tuple(dst)] = logd[tuple(src)]
            add |= candidates & nb_in & (np.abs(logd - nb_log) <= thr)
    return add


def depth_proposals(
    depth: Any,
    *,
    jump: float = 0.1,
    min_area: float = 0.002,
    max_area: float = 0.3,
    margin: int = 4,
) -> torch.Tensor:
    """Object proposals from depth discontinuities (method in the module docstring).

    Returns int32 ``[H,W]`` ids ``1..n`` (0 = no object), in the order of the components' first pixel
    (raster order). ``min_area``/``max_area`` are fractions of ``H·W``; ``margin`` (≥ 2) is the width in
    pixels of the surroundings ring.
    """
    if not (0 <= min_area <= max_area <= 1):
        raise ValueError(f"depth_proposals: need 0 <= min_area <= max_area <= 1, got {min_area}, {max_area}")
    if int(margin) < 2:
        raise ValueError(f"depth_proposals: margin must be >= 2 pixels, got {margin}")
    d = _depth_2d(depth)
    H, W = d.shape
    valid = d > 0
    edge = depth_jumps(d, jump)
    logd = np.log(np.where(valid, d, 1.0))
    thr = math.log1p(jump)
    n, labels, stats, _ = cv2.connectedComponentsWithStats((valid & ~edge).astype(np.uint8), connectivity=4)
    out = np.zeros((H, W), dtype=np.int32)
    k3 = np.ones((3, 3), np.uint8)
    kr = np.ones((2 * int(margin) + 1, 2 * int(margin) + 1), np.uint8)
    lo_px, hi_px = min_area * H * W, max_area * H * W
    next_id = 1
    for lab in range(1, n):
        area = stats[lab, cv2.CC_STAT_AREA]
        if not (lo_px <= area <= hi_px):
            continue
        # work in the component's bounding box grown by the ring width: cost ∝ object size
        x, y, w, h = (int(stats[lab, c]) for c in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        r = int(margin) + 1
        win = (slice(max(0, y - r), min(H, y + h + r)), slice(max(0, x - r), min(W, x + w + r)))
        comp = labels[win] == lab
        c8 = comp.astype(np.uint8)
        near = cv2.dilate(c8, k3).astype(bool)
        ring = cv2.dilate(c8, kr).astype(bool) & ~near & valid[win]
        if not ring.any():
            continue
        dw = d[win]
        own = float(np.median(dw[comp]))
        if not float(np.median(dw[ring])) > (1.0 + jump) * own:
            continue
        grown = comp
        for _ in range(2):  # the side of the band, then its corners
            grown = grown | _grow(grown, edge[win] & valid[win], logd[win], thr)
        ow = out[win]
        ow[grown & (ow == 0)] = next_id
        next_id += 1
    return torch.from_numpy(out)


def read_instance_png(path: str | os.PathLike) -> np.ndarray:
    """Read a single-channel uint8 or uint16 id PNG as int32 ``[H,W]`` (0 = background); see
    :func:`rtdepth.data.io.read_id_png`."""
    return read_id_png(path, "instance mask")


def ensure_instances(sample: Sample, mask_dir: str | os.PathLike | None = None, **proposal_options: Any) -> Sample:
    """Return ``sample`` with ``instances``: its own, else ``mask_dir/NAME.png``, else depth proposals.

    ``proposal_options`` go to :func:`depth_proposals`. The input is not modified; the source used is
    logged in ``meta['augment']`` (``instances=mask_dir`` or ``instances=proposals``).
    """
    H, W = check_sample(sample, "ensure_instances")
    if "instances" in sample:
        return sample
    out = copy_sample(sample)
    if mask_dir is not None:
        name = str(sample["meta"].get("name", ""))
        if not name:
            raise ValueError("ensure_instances: sample meta has no 'name' to look up in mask_dir")
        path = Path(mask_dir) / f"{name}.png"
        ids = read_instance_png(path)
        if ids.shape != (H, W):
            raise DataError(f"{path}: instance mask shape {ids.shape} does not match the image (H, W) = {(H, W)}")
        out["instances"] = torch.from_numpy(ids)
        add_note(out, "instances=mask_dir")
    else:
        out["instances"] = depth_proposals(sample["depth"], **proposal_options)
        add_note(out, "instances=proposals")
    return out


def read_stuff_classes(root: str | os.PathLike) -> tuple[str, ...]:
    """The ``"stuff"`` class names listed in ``root/dataset.json`` (empty when the key or file is absent)."""
    path = Path(root) / "dataset.json"
    if not path.is_file():
        return ()
    info = read_json(path, "dataset.json")
    stuff = info.get("stuff", []) if isinstance(info, dict) else []
    if not isinstance(stuff, list) or not all(isinstance(s, str) for s in stuff):
        raise DataError(f"{path}: 'stuff' must be a list of class names, got {stuff!r}")
    return tuple(stuff)


__all__ = ["depth_jumps", "depth_proposals", "ensure_instances", "read_instance_png", "read_stuff_classes"]
