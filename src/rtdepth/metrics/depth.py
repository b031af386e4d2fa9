"""The standard depth metrics of one image (KITTI / NYU conventions), computed in float64.

On the N valid pixels (see :mod:`rtdepth.metrics.protocols`), with p the prediction clamped to
``[min_depth, max_depth]`` (after alignment, if any), g the ground truth and e = ln p − ln g:

====================  ================================================
``abs_rel``           mean |p − g| / g
``sq_rel``            mean (p − g)² / g
``rmse``              sqrt(mean (p − g)²)
``rmse_log``          sqrt(mean e²)
``log10``             mean |log10 p − log10 g|
``silog``             sqrt(mean e² − (mean e)²) · 100
``mae``               mean |p − g|
``d1, d2, d3``        fraction with max(p/g, g/p) < 1.25^k, k = 1, 2, 3
``n_valid``           N
====================  ================================================

An image with no valid pixel gives NaN for every metric (``n_valid`` = 0), or raises with ``strict=True``.

Internally a metric is a function of running sums (:func:`depth_sums`), so that the same code gives the
per-image value and the dataset-level value over pooled pixels (:func:`merge_depth_sums`); the log-error
variance for ``silog`` is merged with Chan et al.'s pairwise update (no cancellation of large sums).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .align import align_prediction, check_align
from .protocols import CropBox, Protocol, get_protocol

DEPTH_KEYS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "log10", "silog", "mae", "d1", "d2", "d3")


class EmptyImageError(ValueError):
    """An image has no valid ground-truth pixel (raised only with ``strict=True``)."""


def as_numpy(x: Any, name: str) -> np.ndarray:
    """A NumPy array from a NumPy array or a torch tensor (floating tensors as float64, any device/dtype)."""
    if hasattr(x, "detach") and hasattr(x, "is_floating_point"):  # torch.Tensor, without importing torch here
        t = x.detach().cpu()
        x = (t.double() if t.is_floating_point() else t).numpy()
    if not isinstance(x, np.ndarray):
        raise TypeError(f"{name} must be a numpy array or torch tensor, got {type(x).__name__}")
    return x


def to_numpy_2d(x: Any, name: str) -> np.ndarray:
    """A NumPy or torch depth map ``[H,W]``, ``[1,H,W]`` or ``[1,1,H,W]`` as float64 ``[H,W]``."""
    x = as_numpy(x, name)
    if x.ndim > 2 and all(s == 1 for s in x.shape[:-2]):
        x = x.reshape(x.shape[-2:])
    if x.ndim != 2:
        raise ValueError(f"{name} must be one image of shape [H,W], [1,H,W] or [1,1,H,W], got {tuple(x.shape)}")
    if x.dtype == bool or not (np.issubdtype(x.dtype, np.floating) or np.issubdtype(x.dtype, np.integer)):
        raise TypeError(f"{name} must hold real numbers, got dtype {x.dtype}")
    return x.astype(np.float64, copy=False)


@dataclass
class PreparedPair:
    """A prediction and its ground truth, cropped by the protocol, aligned and clamped, ready for metrics."""

    pred: np.ndarray        #: float64 [h,w], aligned then clamped to [min_depth, max_depth]
    gt: np.ndarray          #: float64 [h,w], the raw ground truth inside the crop
    valid: np.ndarray       #: bool [h,w]: finite, min_depth < gt < max_depth
    box: CropBox            #: the crop, in the full image
    min_depth: float
    max_depth: float
    align: str | None = None
    scale: float = 1.0
    shift: float = 0.0

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())


def prepare_pair(pred: Any, gt: Any, *, protocol: str | Protocol = "none", min_depth: float | None = None,
                 max_depth: float | None = None, align: str | None = None,
                 align_space: str = "depth") -> PreparedPair:
    """Check shapes, crop, select valid pixels, align (before clamping) and clamp the prediction.

    ``min_depth``/``max_depth`` default to the protocol's (1e-3 and ∞ for ``"none"``); explicit values win.
    """
    proto = get_protocol(protocol)
    check_align(align, align_space)
    p = to_numpy_2d(pred, "pred")
    g = to_numpy_2d(gt, "gt")
    if p.shape != g.shape:
        raise ValueError(f"pred shape {p.shape} differs from gt shape {g.shape}: resize the prediction to the "
                         f"ground truth's size first (rtdepth.models.resize_depth)")
    lo, hi = proto.limits(min_depth, max_depth)
    box = proto.crop_box(*g.shape)
    r0, r1, c0, c1 = box
    p, g = p[r0:r1, c0:c1], g[r0:r1, c0:c1]
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(g) & (g > lo) & (g < hi)
    finite = np.isfinite(p)
    bad = valid & ~finite
    if bad.any():
        raise ValueError(f"pred has {int(bad.sum())} non-finite value(s) (NaN/inf) at valid ground-truth pixels")
    if not finite.all():  # outside the valid pixels they count for nothing: make them harmless
        p = np.where(finite, p, lo)
    scale, shift = 1.0, 0.0
    if align is not None:
        if valid.any():
            p, scale, shift = align_prediction(p, g, valid, align, align_space, hi)
        else:
            scale, shift = math.nan, math.nan
    p = np.clip(p, lo, hi)
    return PreparedPair(p, g, valid, box, lo, hi, align, scale, shift)


def depth_sums(prep: PreparedPair) -> dict[str, float]:
    """The running sums behind every metric of :data:`DEPTH_KEYS`, over the valid pixels of ``prep``."""
    p = prep.pred[prep.valid]
    g = prep.gt[prep.valid]
    n = int(p.size)
    if n == 0:
        return {"n": 0, "abs_rel": 0.0, "sq_rel": 0.0, "sq": 0.0, "abs": 0.0, "sq_log": 0.0, "abs_log10": 0.0,
                "log_mean": 0.0, "log_m2": 0.0, "d1": 0, "d2": 0, "d3": 0}
    err = p - g
    e = np.log(p) - np.log(g)
    ratio = np.maximum(p / g, g / p)
    e_mean = float(e.mean())
    return {
        "n": n,
        "abs_rel": float(np.sum(np.abs(err) / g)),
        "sq_rel": float(np.sum(err * err / g)),
        "sq": float(np.dot(err, err)),
        "abs": float(np.sum(np.abs(err))),
        "sq_log": float(np.dot(e, e)),
        "abs_log10": float(np.sum(np.abs(np.log10(p) - np.log10(g)))),
        "log_mean": e_mean,
        "log_m2": float(np.sum((e - e_mean) ** 2)),
        "d1": int(np.sum(ratio < 1.25)),
        "d2": int(np.sum(ratio < 1.25 ** 2)),
        "d3": int(np.sum(ratio < 1.25 ** 3)),
    }


def merge_depth_sums(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    """Pool the pixels of two sum records (plain sums add; mean/M2 of e merge by Chan's formula)."""
    na, nb = a["n"], b["n"]
    n = na + nb
    out = {k: a[k] + b[k] for k in a if k not in ("log_mean", "log_m2")}
    if n == 0:
        out["log_mean"], out["log_m2"] = 0.0, 0.0
        return out
    delta = b["log_mean"] - a["log_mean"]
    out["log_mean"] = a["log_mean"] + delta * nb / n
    out["log_m2"] = a["log_m2"] + b["log_m2"] + delta * delta * na * nb / n
    return out


def finalize_depth(s: dict[str, float]) -> dict[str, float]:
    """Metrics from a sum record; NaN for every metric when it holds no pixel."""
    n = s["n"]
    if n == 0:
        out = {k: math.nan for k in DEPTH_KEYS}
    else:
        out = {
            "abs_rel": s["abs_rel"] / n,
            "sq_rel": s["sq_rel"] / n,
            "rmse": math.sqrt(s["sq"] / n),
            "rmse_log": math.sqrt(s["sq_log"] / n),
            "log10": s["abs_log10"] / n,
            "silog": math.sqrt(max(s["log_m2"] / n, 0.0)) * 100.0,
            "mae": s["abs"] / n,
            "d1": s["d1"] / n,
            "d2": s["d2"] / n,
            "d3": s["d3"] / n,
        }
    out["n_valid"] = int(n)
    return out


def depth_metrics(pred: Any, gt: Any, *, protocol: str | Protocol = "none", min_depth: float | None = None,
                  max_depth: float | None = None, align: str | None = None, align_space: str = "depth",
                  strict: bool = False) -> dict[str, float]:
    """The metrics of :data:`DEPTH_KEYS` (plus ``n_valid``) for one image, NumPy or torch, H×W or 1×H×W.

    ``pred`` must be at ``gt``'s resolution. ``protocol`` sets the crop and the depth range (explicit
    ``min_depth``/``max_depth`` override it); ``align`` (None, ``"median"``, ``"lstsq"``, ``"scale_shift"``)
    is fitted on the valid pixels in ``align_space`` and applied before clamping; with ``align`` the result
    also holds the fitted ``scale`` and ``shift``. No valid pixel: NaN metrics, or
    :class:`EmptyImageError` when ``strict``.

    >>> import numpy as np
    >>> depth_metrics(np.array([[2.0, 4.0]]), np.array([[1.0, 4.0]]))["abs_rel"]
    0.5
    """
    prep = prepare_pair(pred, gt, protocol=protocol, min_depth=min_depth, max_depth=max_depth,
                        align=align, align_space=align_space)
    if strict and prep.n_valid == 0:
        raise EmptyImageError(f"no valid ground-truth pixel ({prep.min_depth} < gt < {prep.max_depth} inside "
                              f"crop {prep.box} of protocol {get_protocol(protocol).name!r})")
    out = finalize_depth(depth_sums(prep))
    if align is not None:
        out["scale"], out["shift"] = prep.scale, prep.shift
    return out
