"""Structure-aware metrics: RASE-Net's foreground δ1, edge accuracy, Grad-MAE, Edge-MAE, high-error rate, and
the iBims-1 depth-boundary errors (Koch et al., ECCV-W 2018).

RASE-Net names its metrics but does not define them; the definitions implemented here are, on the valid
pixels V of the protocol crop (p the clamped, optionally aligned prediction, g the ground truth):

``fg_d1``
    δ1 = fraction of F with max(p/g, g/p) < 1.25, where the foreground F = V ∩ {instances > 0} when an
    instance map is given, else V ∩ {g < g_min + 0.5·(g_max − g_min)} with g_min/g_max over V (the near half of
    the ground-truth depth range, the same min-max "nearness" prior as RASE-Net's SEU, Eq. 6–7 with τ = 0.5).
``edge_acc``
    F1 score of the predicted depth edges against the ground-truth depth edges with a 1-pixel tolerance:
    P = |J_p ∩ D(J_g)| / |J_p|, R = |J_g ∩ D(J_p)| / |J_g|, F1 = 2PR / (P + R), D = 3×3 dilation (Chebyshev
    distance ≤ 1). The tolerance absorbs the ±1 px ambiguity of where non-maximum suppression puts a step
    edge while still failing any real displacement; F1 penalises both missing edges (R) and spurious ones
    (P). NaN when g has no edge; 0 when g has edges and p none.
    The edges J are **depth jumps** (:func:`jump_edges`): Canny on log depth with σ = ``edge_sigma`` (2 px)
    and the Sobel response rescaled by σ√(2π)/8, so that an ideal step from d to d·r responds with log r
    whatever σ; the strong threshold is a relative jump of ``edge_jump`` (10 %: log 1.1), the weak one half
    of it. Log depth makes an edge a *relative* jump — a car 5 m before a wall at 10 m is the same edge at
    any range and in any unit, where min-max normalised depth hides near edges behind the far range — and
    a blurred edge (or one spread over the 4×4 pixels of an upsampled stride-4 prediction) responds with
    less than its jump (a step blurred by σ_b: log r·σ/√(σ² + σ_b²)), so blur lowers EdgeAcc (tested). The
    iBims-1 edges (min-max normalised depth, fixed thresholds) are kept for ``edge_mae`` and the DBE metrics,
    as that benchmark defines them; with them the edges of smooth low-resolution predictions never fire.
``grad_mae``
    mean over I of |∂x p − ∂x g| + |∂y p − ∂y g| (metres per pixel), with Sobel derivatives scaled by 1/8
    (a unit ramp has derivative 1), and I the pixels whose whole 3×3 neighbourhood is valid.
``edge_mae``
    mean |p − g| over V ∩ D(E_g): the depth error in a 3-pixel band around the ground-truth edges.
``high_err_rate``
    fraction of V with |p − g| / g > 0.25 (``her_threshold``): pixels with a gross relative error. Unlike
    1 − δ1 (which fails p < 0.8 g) it is symmetric in the absolute relative error.
``dbe_acc``, ``dbe_comp``
    iBims-1 depth-boundary errors, as in the authors' evaluation script: edges E_p, E_g from Canny (σ = √2,
    thresholds 0.15 / 0.3) on depth min-max normalised to [0, 1] over V; D_g, D_p the Euclidean distance
    transforms to E_g, E_p; θ = 10 px.
    ``dbe_acc`` = mean of D_g over the predicted edges with D_g < θ (θ if there is none);
    ``dbe_comp`` = (Σ_{E_p} min(D_g, θ) + Σ_{E_g} min(D_p, θ)) / (|E_p| + |E_g|) (θ if no predicted edge lies
    within θ of a gt edge). NaN when g has no edge. The paper's prose calls ε_comp the distance from gt
    edges to predicted ones; the script (which produced the published numbers) uses this symmetric mean.

Deviations from iBims-1, stated: iBims-1 uses hand-annotated gt edges; without them (``gt_edges=None``) E_g is
detected by the same Canny on the normalised ground truth. Both detections are restricted to V (Canny's mask),
so holes in the ground truth create no edges and predicted edges over holes are not judged. The boundary
metrics assume dense ground truth (NYU, iBims-1, synthetic); on sparse LiDAR ground truth they are not
meaningful.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from .depth import PreparedPair, as_numpy, prepare_pair
from .edges import canny, dilate3, distance_to_edges, erode3
from .protocols import Protocol

STRUCTURE_KEYS = ("fg_d1", "edge_acc", "grad_mae", "edge_mae", "high_err_rate", "dbe_acc", "dbe_comp")


@dataclass(frozen=True)
class StructureConfig:
    """Parameters of the structure metrics (defaults: iBims-1 Canny and θ; RASE-Net-style foreground)."""

    canny_sigma: float = math.sqrt(2.0)
    canny_low: float = 0.15
    canny_high: float = 0.3
    dbe_theta: float = 10.0
    her_threshold: float = 0.25
    fg_fraction: float = 0.5
    edge_sigma: float = 2.0
    edge_jump: float = 0.1

    def __post_init__(self) -> None:
        if self.canny_sigma <= 0 or not 0 <= self.canny_low <= self.canny_high:
            raise ValueError(f"need canny_sigma > 0 and 0 <= canny_low <= canny_high, got {self}")
        if self.edge_sigma <= 0 or self.edge_jump <= 0:
            raise ValueError(f"need edge_sigma > 0 and edge_jump > 0, got {self}")
        if self.dbe_theta <= 0 or self.her_threshold <= 0 or not 0 < self.fg_fraction <= 1:
            raise ValueError(f"need dbe_theta > 0, her_threshold > 0 and 0 < fg_fraction <= 1, got {self}")


def normalize_depth(depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Min-max normalise ``depth`` to [0, 1] over ``mask`` (0 outside it, and everywhere for a flat map)."""
    out = np.zeros(depth.shape)
    if not mask.any():
        return out
    v = depth[mask]
    lo, hi = float(v.min()), float(v.max())
    if hi > lo:
        out[mask] = (v - lo) / (hi - lo)
    return out


def depth_edges(depth: np.ndarray, mask: np.ndarray, cfg: StructureConfig = StructureConfig()) -> np.ndarray:
    """iBims-1 depth edges: Canny on the depth map min-max normalised over ``mask``, detection inside ``mask``."""
    return canny(normalize_depth(depth, mask), cfg.canny_sigma, cfg.canny_low, cfg.canny_high, mask=mask)


def jump_edges(depth: np.ndarray, mask: np.ndarray, sigma: float = 2.0, jump: float = 0.1) -> np.ndarray:
    """Depth-jump edges (bool ``[H,W]``): Canny on ``log depth`` inside ``mask`` whose smoothed, σ√(2π)/8-scaled
    Sobel response is ≥ log(1 + ``jump``) (strong) or ≥ half of it (weak, hysteresis); see ``edge_acc`` above."""
    depth = np.asarray(depth, dtype=np.float64)
    mask = np.asarray(mask, bool) & np.isfinite(depth) & (depth > 0)
    log_d = np.where(mask, np.log(np.where(mask, depth, 1.0)), 0.0)
    scale = 8.0 / (sigma * math.sqrt(2.0 * math.pi))  # Sobel response of a unit log step after smoothing σ
    high = math.log1p(jump) * scale
    return canny(log_d, sigma, 0.5 * high, high, mask=mask)


def depth_boundary_errors(pred_edges: np.ndarray, gt_edges: np.ndarray, theta: float = 10.0) -> tuple[float, float]:
    """iBims-1 ``(dbe_acc, dbe_comp)`` of two edge maps (see the module docstring); NaN, NaN without gt edges."""
    pred_edges, gt_edges = np.asarray(pred_edges, bool), np.asarray(gt_edges, bool)
    if pred_edges.shape != gt_edges.shape:
        raise ValueError(f"pred_edges shape {pred_edges.shape} differs from gt_edges shape {gt_edges.shape}")
    if not gt_edges.any():
        return math.nan, math.nan
    d_gt = distance_to_edges(gt_edges)
    near = pred_edges & (d_gt < theta)
    if not near.any():
        return float(theta), float(theta)
    acc = float(d_gt[near].mean())
    d_pred = distance_to_edges(pred_edges)
    total = np.minimum(d_gt[pred_edges], theta).sum() + np.minimum(d_pred[gt_edges], theta).sum()
    comp = float(total / (pred_edges.sum() + gt_edges.sum()))
    return acc, comp


def to_shape(gt: Any) -> tuple[int, int]:
    """The ``(H, W)`` of a depth map given as ``[H,W]``, ``[1,H,W]`` or ``[1,1,H,W]``."""
    return tuple(int(s) for s in gt.shape[-2:])  # type: ignore[return-value]


def crop_map(x: Any, box: tuple[int, int, int, int], shape: tuple[int, int], name: str) -> np.ndarray:
    """Crop a per-pixel map (instances, edges) given at the gt's full ``shape`` to the protocol ``box``."""
    x = as_numpy(x, name)
    if x.ndim > 2 and all(s == 1 for s in x.shape[:-2]):
        x = x.reshape(x.shape[-2:])
    if x.shape != shape:
        raise ValueError(f"{name} shape {x.shape} differs from gt shape {shape}")
    r0, r1, c0, c1 = box
    return x[r0:r1, c0:c1]


def structure_sums(prep: PreparedPair, instances: np.ndarray | None = None, gt_edges: np.ndarray | None = None,
                   cfg: StructureConfig = StructureConfig()) -> dict[str, float]:
    """Counts and sums behind :data:`STRUCTURE_KEYS` for one prepared image (``instances``/``gt_edges``
    already cropped like ``prep``). The DBE values are per image (they are averaged over images, never pooled)."""
    p, g, v = prep.pred, prep.gt, prep.valid
    out: dict[str, float] = {"n": int(v.sum())}
    if out["n"] == 0:
        return {**out, "n_fg": 0, "fg_d1": 0, "n_pe": 0, "tp_p": 0, "n_ge": 0, "tp_g": 0, "n_grad": 0,
                "grad": 0.0, "n_band": 0, "band": 0.0, "her": 0, "dbe_acc": math.nan, "dbe_comp": math.nan}
    gv = np.where(v, g, 1.0)  # safe denominators outside V
    ratio = np.maximum(p / gv, gv / p)

    if instances is not None:
        fg = v & (instances > 0)
    else:
        g_min, g_max = float(g[v].min()), float(g[v].max())
        fg = v & (gv < g_min + cfg.fg_fraction * (g_max - g_min))
    out["n_fg"] = int(fg.sum())
    out["fg_d1"] = int((ratio[fg] < 1.25).sum())

    e_p = depth_edges(p, v, cfg)
    e_g = depth_edges(g, v, cfg) if gt_edges is None else (np.asarray(gt_edges, bool) & v)
    near_g = dilate3(e_g)
    j_p = jump_edges(p, v, cfg.edge_sigma, cfg.edge_jump)
    j_g = jump_edges(g, v, cfg.edge_sigma, cfg.edge_jump) if gt_edges is None else e_g
    near_jg, near_jp = dilate3(j_g), dilate3(j_p)
    out["n_pe"], out["tp_p"] = int(j_p.sum()), int((j_p & near_jg).sum())
    out["n_ge"], out["tp_g"] = int(j_g.sum()), int((j_g & near_jp).sum())

    interior = erode3(v)
    if interior.any():
        d = p - np.where(v, g, p)  # the error where valid; interior pixels only read valid neighbours
        dx = cv2.Sobel(d, cv2.CV_64F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
        dy = cv2.Sobel(d, cv2.CV_64F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
        out["n_grad"] = int(interior.sum())
        out["grad"] = float((np.abs(dx) + np.abs(dy))[interior].sum())
    else:
        out["n_grad"], out["grad"] = 0, 0.0

    band = v & near_g
    out["n_band"] = int(band.sum())
    out["band"] = float(np.abs(p - g)[band].sum())
    out["her"] = int((np.abs(p - gv)[v] / gv[v] > cfg.her_threshold).sum())
    out["dbe_acc"], out["dbe_comp"] = depth_boundary_errors(e_p, e_g, cfg.dbe_theta)
    return out


def merge_structure_sums(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    """Pool two records: counts and sums add; the per-image DBE values are dropped (see the accumulator)."""
    return {k: a[k] + b[k] for k in a if k not in ("dbe_acc", "dbe_comp")}


def _f1(tp_p: float, n_pe: float, tp_g: float, n_ge: float) -> float:
    if n_ge == 0:
        return math.nan
    precision = tp_p / n_pe if n_pe else 0.0
    recall = tp_g / n_ge
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


def finalize_structure(s: dict[str, float]) -> dict[str, float]:
    """Metrics from a record (NaN where a metric has no pixel to be computed on)."""
    def ratio(num: float, den: float) -> float:
        return num / den if den else math.nan

    return {
        "fg_d1": ratio(s["fg_d1"], s["n_fg"]),
        "edge_acc": _f1(s["tp_p"], s["n_pe"], s["tp_g"], s["n_ge"]),
        "grad_mae": ratio(s["grad"], s["n_grad"]),
        "edge_mae": ratio(s["band"], s["n_band"]),
        "high_err_rate": ratio(s["her"], s["n"]),
        "dbe_acc": s.get("dbe_acc", math.nan),
        "dbe_comp": s.get("dbe_comp", math.nan),
    }


def structure_metrics(pred: Any, gt: Any, *, instances: Any = None, gt_edges: Any = None,
                      protocol: str | Protocol = "none", min_depth: float | None = None,
                      max_depth: float | None = None, align: str | None = None, align_space: str = "depth",
                      config: StructureConfig | None = None) -> dict[str, float]:
    """The metrics of :data:`STRUCTURE_KEYS` for one image (definitions in the module docstring).

    ``instances`` (int ``[H,W]``, 0 = background) defines the foreground; ``gt_edges`` (bool ``[H,W]``)
    replaces the detected gt edges (e.g. iBims-1's annotated edges). Cropping, the valid range, alignment
    and clamping are those of :func:`rtdepth.metrics.depth_metrics`.
    """
    prep = prepare_pair(pred, gt, protocol=protocol, min_depth=min_depth, max_depth=max_depth,
                        align=align, align_space=align_space)
    shape = to_shape(gt)
    inst = None if instances is None else crop_map(instances, prep.box, shape, "instances")
    edges = None if gt_edges is None else crop_map(gt_edges, prep.box, shape, "gt_edges").astype(bool)
    return finalize_structure(structure_sums(prep, inst, edges, config or StructureConfig()))
