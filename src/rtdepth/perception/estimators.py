"""Classical image-quality estimators (no learning), one pure function each, on float RGB in [0,1].

- :func:`noise_sigma` — Donoho's wavelet MAD: ``σ̂ = median(|HH₁|) / 0.6745`` on the finest diagonal Haar
  sub-band ``HH₁ = (a − b − c + d) / 2`` of each 2×2 block (for white noise ``var(HH₁) = σ²``), averaged
  over channels.
- :func:`laplacian_variance` — sharpness ``var(∇²Y)`` of the luminance (Pech-Pacheco et al. 2000).
- :func:`blur_anisotropy` — ``1 − λ_min/λ_max`` of the gradient structure tensor summed over the image:
  motion blur removes gradient energy along one direction, defocus removes it isotropically.
- :func:`luminance_stats` — mean, median and 95th percentile of ``Y = 0.299R + 0.587G + 0.114B``.
- :func:`dark_channel` — He et al.'s ``min_{y∈Ω(x)} min_c I_c(y)`` over a square patch; haze lifts it.
- :func:`blockiness` — JPEG's 8×8 grid: ``(mean |Δ| across block boundaries + ε) / (mean |Δ| elsewhere + ε)``,
  rows and columns averaged (1 for a grid-free image; ε = 1e-4 keeps flat images at 1).
- :func:`streak_fraction` — rain: fraction of pixels in thin bright near-vertical structures, a white
  top-hat with a horizontal line element thresholded.
"""

from __future__ import annotations

import cv2
import numpy as np

MAD_TO_SIGMA = 0.6745


def luminance(image: np.ndarray) -> np.ndarray:
    """``Y = 0.299R + 0.587G + 0.114B`` (float32 ``[H,W]``)."""
    return (image[..., 0] * 0.299 + image[..., 1] * 0.587 + image[..., 2] * 0.114).astype(np.float32)


def haar_hh(channel: np.ndarray) -> np.ndarray:
    """Finest diagonal Haar detail ``(a − b − c + d) / 2`` of each 2×2 block."""
    h, w = channel.shape[0] // 2 * 2, channel.shape[1] // 2 * 2
    x = channel[:h, :w].astype(np.float32)
    return (x[0::2, 0::2] - x[0::2, 1::2] - x[1::2, 0::2] + x[1::2, 1::2]) / 2.0


def noise_sigma(image: np.ndarray) -> float:
    """Wavelet-MAD noise σ (intensity units of the image), mean over the colour channels."""
    return float(np.mean([np.median(np.abs(haar_hh(image[..., c]))) / MAD_TO_SIGMA for c in range(image.shape[2])]))


def laplacian_variance(image: np.ndarray) -> float:
    """``var(∇²Y)`` with the 3×3 Laplacian, on the luminance in [0,1]."""
    return float(cv2.Laplacian(luminance(image), cv2.CV_32F, ksize=1).var())


def blur_anisotropy(image: np.ndarray) -> float:
    """``1 − λ_min/λ_max`` of ``Σ [gx², gxgy; gxgy, gy²]`` (Sobel gradients of the luminance)."""
    y = luminance(image)
    gx = cv2.Sobel(y, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(y, cv2.CV_32F, 0, 1, ksize=3)
    a, b, c = float((gx * gx).mean()), float((gx * gy).mean()), float((gy * gy).mean())
    tr, det = a + c, a * c - b * b
    disc = np.sqrt(max(tr * tr / 4 - det, 0.0))
    lmax, lmin = tr / 2 + disc, tr / 2 - disc
    return float(1.0 - lmin / lmax) if lmax > 0 else 0.0


def luminance_stats(image: np.ndarray) -> dict[str, float]:
    """Mean, median and 95th percentile of the luminance."""
    y = luminance(image)
    return {"mean": float(y.mean()), "median": float(np.median(y)), "p95": float(np.percentile(y, 95))}


def dark_channel(image: np.ndarray, patch: int = 15) -> np.ndarray:
    """``D(x) = min_{y∈Ω(x)} min_c I_c(y)`` with a ``patch``×``patch`` window (grey erosion)."""
    m = image.min(axis=2).astype(np.float32)
    return cv2.erode(m, cv2.getStructuringElement(cv2.MORPH_RECT, (patch, patch)), borderType=cv2.BORDER_REFLECT)


def blockiness(image: np.ndarray, block: int = 8) -> float:
    """Mean |Δx| of the luminance across 8-px block boundaries / mean |Δx| elsewhere (rows and columns)."""
    y = luminance(image)
    ratios = []
    for d in (np.abs(np.diff(y, axis=1)), np.abs(np.diff(y, axis=0)).T):
        cols = np.arange(d.shape[1])
        at = (cols % block) == block - 1
        ratios.append((d[:, at].mean() + 1e-4) / (d[:, ~at].mean() + 1e-4))
    return float(np.mean(ratios))


def streak_fraction(image: np.ndarray, width: int = 7, threshold: float = 0.06) -> float:
    """Fraction of pixels whose white top-hat with a horizontal 1×``width`` element exceeds ``threshold``
    and that continue vertically (the top-hat also exceeds it one pixel above and below)."""
    y = luminance(image)
    th = cv2.morphologyEx(y, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_RECT, (width, 1)))
    m = th > threshold
    vertical = m[1:-1] & m[:-2] & m[2:]
    return float(vertical.mean())


def classical_features(image: np.ndarray) -> dict[str, float]:
    """Every classical estimate of one image (the classical assessor's inputs)."""
    lum = luminance_stats(image)
    return {
        "noise_sigma": noise_sigma(image),
        "laplacian_var": laplacian_variance(image),
        "anisotropy": blur_anisotropy(image),
        "lum_mean": lum["mean"],
        "lum_p95": lum["p95"],
        "dark_channel": float(dark_channel(image).mean()),
        "contrast": float(luminance(image).std()),
        "blockiness": blockiness(image),
        "streaks": streak_fraction(image),
    }
