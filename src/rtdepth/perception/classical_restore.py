"""Classical restorers, one per degradation, on float RGB in [0,1] (OpenCV / NumPy).

- noise: non-local means (Buades et al.), ``h`` from the wavelet-MAD σ̂;
- defocus: Wiener deconvolution ``X = K̄·Y / (|K|² + NSR)`` with the severity's disk; motion blur:
  Richardson–Lucy ``x ← x·(k̃ * (y / (k * x)))`` with the estimated kernel — a line of the severity's
  length at the angle of least gradient energy (structure tensor);
- low light: gamma ``γ = log 0.45 / log mean(Y)`` then CLAHE on the L channel of Lab, then light NL-means;
- haze: He et al.'s dark-channel prior: ``A`` from the brightest 0.1 % of the dark channel,
  ``t̃ = 1 − ω·dark(I/A)``, refined by a guided filter (He et al. 2010), ``J = (I − A)/max(t, t₀) + A``;
- rain: thin bright near-vertical streaks removed by a grey opening with a horizontal line element where
  the top-hat is large, then the veil ``I = J(1 − v) + v·A`` inverted with ``v`` of the severity;
- JPEG: deblocking by an edge-preserving bilateral filter whose range grows with the severity.
"""

from __future__ import annotations

import cv2
import numpy as np

from .degradations import disk_kernel, line_kernel, to_uint8
from .estimators import dark_channel, luminance, noise_sigma
from .registry import severity_params
from .report import QualityReport


def _clip(x: np.ndarray) -> np.ndarray:
    return np.clip(x, 0.0, 1.0).astype(np.float32, copy=False)


# --- noise ---------------------------------------------------------------------------------------------------
def nlmeans(image: np.ndarray, sigma: float | None = None, strength: float = 0.9) -> np.ndarray:
    """OpenCV's coloured non-local means with ``h = strength·σ̂·255`` (7×7 patches, 11×11 search)."""
    s = noise_sigma(image) if sigma is None else sigma
    h = float(max(1.0, strength * s * 255.0))
    out = cv2.fastNlMeansDenoisingColored(to_uint8(image), None, h, h, 7, 11)
    return out.astype(np.float32) / 255.0


# --- deblurring ----------------------------------------------------------------------------------------------
def motion_angle(image: np.ndarray) -> float:
    """The blur direction in degrees (0 = horizontal, counter-clockwise as ``line_kernel``): the eigenvector
    of the gradient structure tensor with the smaller eigenvalue (blur removes gradients along it)."""
    y = luminance(image)
    gx = cv2.Sobel(y, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(y, cv2.CV_32F, 0, 1, ksize=3)
    j = np.array([[(gx * gx).mean(), (gx * gy).mean()], [(gx * gy).mean(), (gy * gy).mean()]], np.float64)
    w, v = np.linalg.eigh(j)
    dx, dy = v[:, 0]  # smallest eigenvalue's eigenvector, image axes (y down)
    return float(np.rad2deg(np.arctan2(-dy, dx)) % 180.0)


def _pad_taper(image: np.ndarray, pad: int) -> np.ndarray:
    return cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_REFLECT)


def wiener(image: np.ndarray, kernel: np.ndarray, nsr: float = 0.01) -> np.ndarray:
    """Wiener deconvolution ``X = conj(K)·Y / (|K|² + NSR)`` per channel, reflect-padded against ringing."""
    pad = 2 * max(kernel.shape)
    x = _pad_taper(image.astype(np.float32), pad)
    h, w = x.shape[:2]
    kp = np.zeros((h, w), np.float32)
    kh, kw = kernel.shape
    kp[:kh, :kw] = kernel
    kp = np.roll(kp, (-(kh // 2), -(kw // 2)), axis=(0, 1))
    K = np.fft.rfft2(kp)
    G = np.conj(K) / (np.abs(K) ** 2 + nsr)
    out = np.stack([np.fft.irfft2(np.fft.rfft2(x[..., c]) * G, s=(h, w)) for c in range(3)], axis=-1)
    return _clip(out[pad:-pad, pad:-pad])


def richardson_lucy(image: np.ndarray, kernel: np.ndarray, iterations: int = 15) -> np.ndarray:
    """Richardson–Lucy: ``x ← x · (k̃ * (y / (k * x)))`` with ``k̃`` the flipped kernel."""
    pad = 2 * max(kernel.shape)
    y = _pad_taper(image.astype(np.float32), pad) + 1e-4
    x = y.copy()
    kf = cv2.flip(kernel, -1)
    for _ in range(iterations):
        conv = cv2.filter2D(x, -1, kf, borderType=cv2.BORDER_REFLECT)  # filter2D correlates: k * x
        x = x * cv2.filter2D(y / np.maximum(conv, 1e-6), -1, kernel, borderType=cv2.BORDER_REFLECT)
    return _clip(x[pad:-pad, pad:-pad])


def estimated_kernel(image: np.ndarray, report: QualityReport) -> np.ndarray:
    """The blur kernel for the report: the severity's length at :func:`motion_angle`, or its disk."""
    sev = max(1, report.severity)
    if report.primary == "defocus":
        return disk_kernel(severity_params("defocus", sev)["radius"])
    return line_kernel(severity_params("motion_blur", sev)["length"], motion_angle(image))


def deblur(image: np.ndarray, report: QualityReport, nsr: float = 0.008, iterations: int = 10) -> np.ndarray:
    """Defocus: Wiener with the disk; motion: Richardson–Lucy with the estimated line (RL tolerates the
    angle error of the estimate better than Wiener does)."""
    k = estimated_kernel(image, report)
    if report.primary == "defocus":
        return wiener(image, k, nsr)
    return richardson_lucy(image, k, iterations)


# --- low light -----------------------------------------------------------------------------------------------
def enhance_low_light(image: np.ndarray, target: float = 0.45, clip_limit: float = 1.5) -> np.ndarray:
    """Gamma to bring ``mean(Y)`` to ``target``, CLAHE on Lab L, then NL-means for the lifted noise."""
    m = float(np.clip(luminance(image).mean(), 1e-3, 0.99))
    gamma = float(np.clip(np.log(target) / np.log(m), 0.2, 1.0))
    x = np.power(np.clip(image, 0, 1), gamma)
    lab = cv2.cvtColor(to_uint8(x), cv2.COLOR_RGB2LAB)
    lab[..., 0] = cv2.createCLAHE(clipLimit=clip_limit, tileGridSize=(4, 4)).apply(lab[..., 0])
    x = cv2.cvtColor(lab, cv2.COLOR_LAB2RGB).astype(np.float32) / 255.0
    return nlmeans(x, strength=1.0)


# --- haze ----------------------------------------------------------------------------------------------------
def guided_filter(guide: np.ndarray, src: np.ndarray, radius: int = 20, eps: float = 1e-3) -> np.ndarray:
    """He et al.'s guided filter with a grey guide: ``q = mean(a)·I + mean(b)``, ``a = cov(I,p)/(var(I)+ε)``."""
    k = (2 * radius + 1, 2 * radius + 1)
    box = lambda z: cv2.boxFilter(z, cv2.CV_32F, k, borderType=cv2.BORDER_REFLECT)  # noqa: E731
    mi, mp = box(guide), box(src)
    a = (box(guide * src) - mi * mp) / (box(guide * guide) - mi * mi + eps)
    b = mp - a * mi
    return box(a) * guide + box(b)


def dehaze(image: np.ndarray, omega: float = 0.95, t0: float = 0.1, patch: int = 15) -> np.ndarray:
    """Dark-channel-prior dehazing with guided-filter refinement of the transmission."""
    dark = dark_channel(image, patch)
    n = max(1, dark.size // 1000)
    idx = np.argsort(dark.ravel())[-n:]
    A = image.reshape(-1, 3)[idx].max(axis=0).clip(0.05, 1.0)
    t = 1.0 - omega * dark_channel(image / A, patch)
    t = guided_filter(luminance(image), t.astype(np.float32), radius=20, eps=1e-3)
    t = np.maximum(t, t0)[..., None]
    return _clip((image - A) / t + A)


# --- rain ----------------------------------------------------------------------------------------------------
def derain(image: np.ndarray, report: QualityReport, width: int = 7, threshold: float = 0.02) -> np.ndarray:
    """Remove thin bright vertical streaks (opening with a 1×``width`` line where the top-hat exceeds
    ``threshold``), then invert the veil of the severity: ``J = (I − v·0.8)/(1 − v)``."""
    se = cv2.getStructuringElement(cv2.MORPH_RECT, (width, 1))
    opened = cv2.morphologyEx(image.astype(np.float32), cv2.MORPH_OPEN, se)
    top = (image - opened).max(axis=2, keepdims=True)
    mask = cv2.GaussianBlur((top > threshold).astype(np.float32)[..., 0], (3, 3), 0)[..., None]
    x = image * (1 - mask) + opened * mask
    v = severity_params("rain", max(1, report.severity))["veil"]
    return _clip((x - v * 0.8) / (1.0 - v))


# --- JPEG ----------------------------------------------------------------------------------------------------
def deblock(image: np.ndarray, report: QualityReport) -> np.ndarray:
    """Edge-preserving smoothing of block edges: a bilateral filter, range σ growing with the severity."""
    sev = max(1, report.severity)
    return _clip(cv2.bilateralFilter(image.astype(np.float32), 5, 0.03 + 0.02 * sev, 1.5 + 0.25 * sev))
