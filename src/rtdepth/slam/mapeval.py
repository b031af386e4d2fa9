"""Map quality: views rendered from the map at held-out poses against the frames (MAV-SLAM Table 4).

PSNR ``= 10·log10(255² / MSE)`` and SSIM (Wang et al. 2004, scikit-image, Gaussian window) of the rendered
colour against the frame, and depth L1 ``= mean |d_render − d_ref|`` over pixels valid in both (metres),
with the rendered coverage (fraction of pixels the map hits). Statistics are summed per view and pooled by
:func:`merge_view_stats`, as the depth metrics are.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def view_stats(rendered_rgb: np.ndarray, rendered_depth: np.ndarray, rgb: np.ndarray,
               depth_ref: np.ndarray | None) -> dict[str, float]:
    """PSNR (dB), SSIM, depth L1 (m) and coverage of one rendered view."""
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    if rendered_rgb.shape != rgb.shape:
        raise ValueError(f"rendered view {rendered_rgb.shape} and frame {rgb.shape} differ in shape")
    psnr = float(peak_signal_noise_ratio(rgb, rendered_rgb, data_range=255))
    ssim = float(structural_similarity(rgb, rendered_rgb, channel_axis=2, data_range=255, gaussian_weights=True,
                                       sigma=1.5, use_sample_covariance=False))
    hit = rendered_depth > 0
    out = {"psnr": psnr, "ssim": ssim, "coverage": float(hit.mean()), "depth_l1": float("nan")}
    if depth_ref is not None:
        both = hit & (depth_ref > 0)
        if both.any():
            out["depth_l1"] = float(np.abs(rendered_depth[both] - depth_ref[both]).mean())
    return out


def merge_view_stats(views: list[dict[str, float]]) -> dict[str, Any]:
    """Mean of each statistic over views (NaN entries skipped) and the number of views."""
    if not views:
        return {"views": 0}
    out: dict[str, Any] = {"views": len(views)}
    for key in ("psnr", "ssim", "depth_l1", "coverage"):
        vals = np.array([v[key] for v in views], dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        out[key] = float(vals.mean()) if len(vals) else None
    return out
