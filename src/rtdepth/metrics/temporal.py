"""Flicker: the temporal warp error of a depth video, measured with ground-truth geometry.

For consecutive frames ``t-1 → t`` with ground-truth depth ``D``, intrinsics ``K`` and camera-to-world poses
``T``, each pixel ``p`` of frame ``t`` with valid ground truth is carried into frame ``t-1`` by the true
geometry,

    X_t = D_t(p) · K⁻¹ [p, 1],   X_{t-1} = T_{t-1}⁻¹ T_t X_t,   p' = π(K X_{t-1}),

kept only where ``p'`` lies inside the image and is not occluded (``|D_{t-1}(p') − z(X_{t-1})| ≤ occlusion ·
z(X_{t-1})``). The *prediction* of frame ``t-1`` at ``p'`` (bilinear) is back-projected and moved into frame
``t`` with the same true motion, ``Ŷ_t = T_t⁻¹ T_{t-1} · d_{t-1}(p') K⁻¹ [p', 1]``, and compared with the
prediction of frame ``t``:

    flicker = mean_p |d_t(p) − z(Ŷ_t)| / D_t(p)

A geometrically consistent prediction (the ground truth itself, or any prediction that moves with the scene)
scores 0; a prediction whose global scale jumps from ``s`` to ``s'`` between two frames of a still camera
scores ``|s − s'|``. Like the standard metrics it comes from summable statistics (:func:`flicker_sums` →
:func:`merge_flicker_sums` → :func:`finalize_flicker`), so per-sequence and pooled values share one path.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np


def _check_pair(name: str, a: np.ndarray, shape: tuple[int, ...] | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a depth map [H,W], got shape {a.shape}")
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name} has shape {a.shape}, expected {shape} like the other depth maps")
    return a


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` at float pixel coordinates (inside ``[0, W-1] × [0, H-1]``)."""
    H, W = img.shape
    x0 = np.clip(np.floor(x).astype(np.int64), 0, W - 2)
    y0 = np.clip(np.floor(y).astype(np.int64), 0, H - 2)
    ax, ay = x - x0, y - y0
    return ((1 - ay) * ((1 - ax) * img[y0, x0] + ax * img[y0, x0 + 1])
            + ay * ((1 - ax) * img[y0 + 1, x0] + ax * img[y0 + 1, x0 + 1]))


def flicker_sums(pred_prev: np.ndarray, pred_cur: np.ndarray, gt_prev: np.ndarray, gt_cur: np.ndarray,
                 K: np.ndarray, pose_prev: np.ndarray, pose_cur: np.ndarray,
                 occlusion: float = 0.03) -> dict[str, float]:
    """Summable statistics ``{"err_sum", "count", "pairs"}`` of the warp error of one frame pair (see module)."""
    gt_cur = _check_pair("gt_cur", gt_cur)
    shape = gt_cur.shape
    gt_prev = _check_pair("gt_prev", gt_prev, shape)
    pred_prev = _check_pair("pred_prev", pred_prev, shape)
    pred_cur = _check_pair("pred_cur", pred_cur, shape)
    K = np.asarray(K, dtype=np.float64)
    T0, T1 = np.asarray(pose_prev, dtype=np.float64), np.asarray(pose_cur, dtype=np.float64)
    if K.shape != (3, 3) or T0.shape != (4, 4) or T1.shape != (4, 4):
        raise ValueError(f"K must be 3x3 and poses 4x4, got {K.shape}, {T0.shape}, {T1.shape}")
    if not occlusion > 0:
        raise ValueError(f"occlusion tolerance must be positive, got {occlusion}")
    H, W = shape
    v, u = np.mgrid[0:H, 0:W]
    ok = np.isfinite(gt_cur) & (gt_cur > 0) & np.isfinite(pred_cur) & (pred_cur > 0)
    u, v, z = u[ok].astype(np.float64), v[ok].astype(np.float64), gt_cur[ok]
    Kinv = np.linalg.inv(K)
    rays = Kinv @ np.stack([u, v, np.ones_like(u)])
    cur_to_prev = np.linalg.inv(T0) @ T1
    X = cur_to_prev[:3, :3] @ (rays * z) + cur_to_prev[:3, 3:4]
    zp = X[2]
    front = zp > 1e-6
    proj = K @ X
    with np.errstate(divide="ignore", invalid="ignore"):
        up, vp = proj[0] / proj[2], proj[1] / proj[2]
    inside = front & (up >= 0) & (up <= W - 1) & (vp >= 0) & (vp <= H - 1)
    up, vp, zp = up[inside], vp[inside], zp[inside]
    gt_seen = gt_prev[np.rint(vp).astype(np.int64), np.rint(up).astype(np.int64)]
    visible = (gt_seen > 0) & (np.abs(gt_seen - zp) <= occlusion * zp)
    up, vp = up[visible], vp[visible]
    d_prev = _bilinear(pred_prev, up, vp)
    good = np.isfinite(d_prev) & (d_prev > 0)
    up, vp, d_prev = up[good], vp[good], d_prev[good]
    Y = np.linalg.inv(cur_to_prev)
    back = Y[:3, :3] @ ((Kinv @ np.stack([up, vp, np.ones_like(up)])) * d_prev) + Y[:3, 3:4]
    idx = np.flatnonzero(inside)[visible][good]
    err = np.abs(pred_cur[ok][idx] - back[2]) / z[idx]
    return {"err_sum": float(err.sum()), "count": float(err.size), "pairs": 1.0}


def merge_flicker_sums(parts: list[Mapping[str, float]]) -> dict[str, float]:
    """Add the statistics of several frame pairs (or sequences)."""
    total = {"err_sum": 0.0, "count": 0.0, "pairs": 0.0}
    for p in parts:
        for k in total:
            total[k] += float(p[k])
    return total


def finalize_flicker(sums: Mapping[str, float]) -> dict[str, float]:
    """``{"flicker": mean relative warp error, "pixels": count, "pairs": n}`` (NaN when no pixel was valid)."""
    n = float(sums["count"])
    return {"flicker": float(sums["err_sum"] / n) if n > 0 else float("nan"), "pixels": n,
            "pairs": float(sums["pairs"])}


def sequence_flicker(preds: list[np.ndarray], gts: list[np.ndarray], Ks: list[np.ndarray],
                     poses: list[np.ndarray], occlusion: float = 0.03) -> dict[str, float]:
    """Flicker of a whole sequence: pooled over its consecutive pairs (``K`` of the current frame)."""
    if not (len(preds) == len(gts) == len(Ks) == len(poses)):
        raise ValueError(f"preds, gts, Ks and poses must have the same length, got "
                         f"{len(preds)}, {len(gts)}, {len(Ks)}, {len(poses)}")
    if len(preds) < 2:
        raise ValueError(f"flicker needs at least two frames, got {len(preds)}")
    parts = [flicker_sums(preds[i - 1], preds[i], gts[i - 1], gts[i], Ks[i], poses[i - 1], poses[i], occlusion)
             for i in range(1, len(preds))]
    return finalize_flicker(merge_flicker_sums(parts))
