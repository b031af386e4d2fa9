"""Side-by-side pictures of predictions: RGB | ground truth | prediction | error."""

from __future__ import annotations

import cv2
import numpy as np

from .colormap import apply_colormap, colorize


def label_tile(img: np.ndarray, text: str) -> np.ndarray:
    """``img`` (uint8 RGB) with ``text`` written white on black in its top-left corner."""
    out = img.copy()
    cv2.rectangle(out, (0, 0), (min(out.shape[1], 8 + 7 * len(text)), 16), (0, 0, 0), -1)
    cv2.putText(out, text, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def error_map(pred: np.ndarray, gt: np.ndarray, max_rel: float = 0.5) -> np.ndarray:
    """uint8 RGB picture of the relative error |pred − gt| / gt (0 → black, ≥ ``max_rel`` → white-hot);
    invalid ground truth is drawn dark blue."""
    valid = np.isfinite(gt) & (gt > 0)
    rel = np.zeros(gt.shape, dtype=np.float64)
    rel[valid] = np.abs(pred[valid] - gt[valid]) / gt[valid]
    rgb = apply_colormap(rel / max_rel, "inferno")
    rgb[~valid] = (20, 20, 80)
    return rgb


def comparison_panel(rgb: np.ndarray, gt: np.ndarray, pred: np.ndarray, colormap: str = "turbo",
                     title: str | None = None) -> np.ndarray:
    """uint8 RGB ``[H, 4W, 3]``: image, ground truth, prediction (same colour range as the ground truth),
    and relative error. ``rgb`` uint8 ``[H,W,3]``; ``gt``, ``pred`` metres ``[H,W]`` (gt 0 = invalid)."""
    if rgb.shape[:2] != gt.shape or gt.shape != pred.shape:
        raise ValueError(f"comparison_panel: shapes differ: rgb {rgb.shape}, gt {gt.shape}, pred {pred.shape}")
    valid = gt > 0
    lo, hi = (np.percentile(gt[valid], [2, 98]) if valid.any() else (float(pred.min()), float(pred.max())))
    tiles = [
        label_tile(rgb, title or "RGB"),
        label_tile(colorize(gt, colormap, vmin=lo, vmax=hi), "ground truth"),
        label_tile(colorize(pred, colormap, vmin=lo, vmax=hi), "prediction"),
        label_tile(error_map(pred, gt), "|error|/gt (0-50%)"),
    ]
    return np.concatenate(tiles, axis=1)
