"""Aligning a prediction to the ground truth before metrics (for relative-depth models), fit on valid pixels.

Methods, with p the prediction and y the target on the N valid pixels:

- ``"median"``:      s = median(y) / median(p),  t = 0
- ``"lstsq"``:       s = Σ p·y / Σ p²,  t = 0   (least-squares scale, MAV-SLAM Eq. 2, without its ε)
- ``"scale_shift"``: (s, t) = argmin Σ (s·p + t − y)²  →  s = Σ(p − p̄)(y − ȳ) / Σ(p − p̄)²,  t = ȳ − s·p̄

Spaces (``align_space``):

- ``"depth"``: y = gt and p is depth; the aligned depth is s·p + t.
- ``"disparity"``: the prediction is *relative inverse depth* (disparity, as MiDaS / Depth Anything output),
  y = 1 / gt; the aligned disparity s·p + t is capped below at 1 / max_depth and inverted:
  depth = 1 / max(s·p + t, 1 / max_depth) (the MiDaS evaluation convention). An affine-invariant inverse-depth
  prediction must be aligned in disparity space: an affine map of disparity is not an affine map of depth.
  This needs a finite ``max_depth``.

Degenerate fits keep the prediction usable instead of failing an evaluation: ``median``/``lstsq`` with a zero
denominator return s = 1; ``scale_shift`` with a constant prediction returns s = 0, t = ȳ (the least-squares
optimum among all constant maps).
"""

from __future__ import annotations

import math

import numpy as np

ALIGN_METHODS = ("median", "lstsq", "scale_shift")
ALIGN_SPACES = ("depth", "disparity")


def check_align(align: str | None, align_space: str = "depth") -> None:
    """Validate the ``align`` and ``align_space`` options."""
    if align is not None and align not in ALIGN_METHODS:
        raise ValueError(f"align must be None or one of {list(ALIGN_METHODS)}, got {align!r}")
    if align_space not in ALIGN_SPACES:
        raise ValueError(f"align_space must be one of {list(ALIGN_SPACES)}, got {align_space!r}")


def fit_scale_median(p: np.ndarray, y: np.ndarray) -> float:
    """s = median(y) / median(p) (1 when median(p) is 0)."""
    mp = float(np.median(p))
    return float(np.median(y)) / mp if mp != 0 else 1.0


def fit_scale_lstsq(p: np.ndarray, y: np.ndarray) -> float:
    """s = Σ p·y / Σ p², the least-squares scale (1 when Σ p² is 0)."""
    den = float(np.dot(p, p))
    return float(np.dot(p, y)) / den if den > 0 else 1.0


def fit_scale_shift(p: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(s, t) minimising Σ (s·p + t − y)², from centred sums (numerically stable)."""
    pm, ym = float(p.mean()), float(y.mean())
    pc = p - pm
    den = float(np.dot(pc, pc))
    if den <= 0:
        return 0.0, ym
    s = float(np.dot(pc, y - ym)) / den
    return s, ym - s * pm


def align_prediction(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray, method: str,
                     space: str = "depth", max_depth: float = math.inf) -> tuple[np.ndarray, float, float]:
    """Fit ``method`` in ``space`` on the ``valid`` pixels and apply it to the whole ``pred``.

    Returns ``(aligned_depth, scale, shift)``; see the module docstring for the formulas.
    """
    check_align(method, space)
    if space == "disparity" and not math.isfinite(max_depth):
        raise ValueError("align_space='disparity' needs a finite max_depth (disparities are capped at "
                         "1/max_depth before inversion); pass max_depth or use a protocol that sets one")
    p = pred[valid]
    y = gt[valid] if space == "depth" else 1.0 / gt[valid]
    if method == "median":
        s, t = fit_scale_median(p, y), 0.0
    elif method == "lstsq":
        s, t = fit_scale_lstsq(p, y), 0.0
    else:
        s, t = fit_scale_shift(p, y)
    out = s * pred + t
    if space == "disparity":
        out = 1.0 / np.maximum(out, 1.0 / max_depth)
    return out, s, t
