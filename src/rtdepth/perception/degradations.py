"""Degradation synthesis (MAV-SLAM §4.2): the corruptions the front-end must recognise and undo.

Every degradation is a pure function of an RGB float image ``[H,W,3]`` in [0,1] and explicit physical
parameters; :func:`degrade` maps a *severity* 1–5 to those parameters (each kind's record in
:mod:`.kinds`, variants as data) and a *seed* to the random parts, so ``degrade(x, kind, s, seed)`` is deterministic.

- ``noise``: Poisson shot noise at ``peak`` photons per unit intensity plus Gaussian read noise σ,
  ``y = Poisson(peak·x)/peak + N(0, σ²)``.
- ``motion_blur``: ``y = k * x`` with a line kernel of length ``L`` px at angle θ (anti-aliased); or, for a
  sequence, the camera-motion blur of :func:`camera_motion_blur` from consecutive poses and the depth.
- ``defocus``: ``y = k * x`` with an anti-aliased pillbox (disk) of radius ``r`` px.
- ``low_light``: ``y = e·x^γ`` (exposure × gamma), then shot noise at ``e·peak`` photons and read noise.
- ``haze``: the atmospheric scattering model ``I = J·t + A·(1 − t)``, ``t = exp(−β·d)`` with the depth ``d``.
- ``rain``: streaks (sparse drops smeared by a slanted line kernel, screen-blended) plus a veil ``I·(1−v) + v·A``.
- ``jpeg``: JPEG re-encoding at quality ``q`` (OpenCV / libjpeg, 4:2:0).
"""

from __future__ import annotations

import copy
from typing import Any

import cv2
import numpy as np

from .registry import get_kind, severity_params


# --- input checks --------------------------------------------------------------------------------------------
def check_image(image: Any, name: str = "image") -> np.ndarray:
    """Return ``image`` as float32 ``[H,W,3]`` in [0,1]; uint8 is scaled by 1/255. Anything else is refused."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"{name} must be a numpy array [H,W,3], got {type(image).__name__}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"{name} must have shape [H,W,3] (RGB), got {list(image.shape)}")
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise ValueError(f"{name} must be at least 8x8 pixels, got {image.shape[1]}x{image.shape[0]}")
    if image.dtype == np.uint8:
        return np.divide(image, np.float32(255.0), dtype=np.float32)
    if not np.issubdtype(image.dtype, np.floating):
        raise TypeError(f"{name} must be uint8 or float in [0,1], got {image.dtype}")
    out = image.astype(np.float32, copy=False)
    lo, hi = float(out.min()), float(out.max())  # a NaN makes both NaN, an inf shows in one of them
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"{name} contains NaN or inf")
    if lo < -1e-4 or hi > 1 + 1e-4:
        raise ValueError(f"{name} (float) must lie in [0,1], got range [{lo:.3g}, {hi:.3g}]")
    return out


def check_severity(kind: str, severity: int) -> dict[str, float]:
    """The parameters of ``kind`` at ``severity`` (1..5); errors name the valid values."""
    return severity_params(kind, severity)


def _finish(x: np.ndarray) -> np.ndarray:
    return np.clip(x, 0.0, 1.0).astype(np.float32, copy=False)


# --- kernels -------------------------------------------------------------------------------------------------
def line_kernel(length: float, angle_deg: float, samples_per_px: int = 64) -> np.ndarray:
    """Normalised line kernel of ``length`` px at ``angle_deg`` (0 = horizontal, counter-clockwise), odd size.

    The segment ``[−L/2, L/2]`` through the centre is sampled uniformly (midpoint rule) and each sample is
    binned to its nearest pixel, so an axis-aligned line of integer length is an exact box ``1/L``.
    """
    if length <= 0:
        raise ValueError(f"blur length must be > 0 px, got {length}")
    size = max(3, int(np.ceil(length)) | 1)
    c = size // 2
    n = max(1, int(round(samples_per_px * length)))
    t = -length / 2 + (np.arange(n) + 0.5) * length / n
    a = np.deg2rad(angle_deg)
    xs = np.clip(np.floor(c + t * np.cos(a) + 0.5).astype(int), 0, size - 1)
    ys = np.clip(np.floor(c - t * np.sin(a) + 0.5).astype(int), 0, size - 1)
    k = np.zeros((size, size), np.float64)
    np.add.at(k, (ys, xs), 1.0)
    return (k / k.sum()).astype(np.float32)


def disk_kernel(radius: float, supersample: int = 8) -> np.ndarray:
    """Normalised anti-aliased pillbox of ``radius`` px (the defocus point-spread function of a thin lens)."""
    if radius <= 0:
        raise ValueError(f"defocus radius must be > 0 px, got {radius}")
    size = 2 * int(np.ceil(radius)) + 1
    s = supersample
    coords = (np.arange(size * s) + 0.5) / s - size / 2.0
    yy, xx = np.meshgrid(coords, coords, indexing="ij")
    inside = (xx ** 2 + yy ** 2 <= radius ** 2).astype(np.float32)
    k = inside.reshape(size, s, size, s).sum(axis=(1, 3))
    return (k / k.sum()).astype(np.float32)


def convolve(image: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``k * x`` per channel (true convolution, reflected borders)."""
    return cv2.filter2D(image, -1, cv2.flip(kernel, -1), borderType=cv2.BORDER_REFLECT)


# --- the degradations (pure functions of explicit parameters) -------------------------------------------------
def sensor_noise(image: np.ndarray, sigma: float, peak: float | None, rng: np.random.Generator) -> np.ndarray:
    """``Poisson(peak·x)/peak + N(0, σ²)``, clipped to [0,1]; ``peak=None`` is Gaussian only."""
    x = image.astype(np.float64)
    if peak is not None and np.isfinite(peak):
        x = rng.poisson(np.clip(x, 0, 1) * peak) / peak
    return _finish(x + rng.normal(0.0, sigma, x.shape))


def motion_blur(image: np.ndarray, length: float, angle_deg: float) -> np.ndarray:
    """Uniform linear motion blur: ``k_{L,θ} * x``."""
    return _finish(convolve(image, line_kernel(length, angle_deg)))


def defocus_blur(image: np.ndarray, radius: float) -> np.ndarray:
    """Defocus blur: ``disk_r * x``."""
    return _finish(convolve(image, disk_kernel(radius)))


def low_light(image: np.ndarray, exposure: float, gamma: float, peak: float, read_sigma: float,
              rng: np.random.Generator) -> np.ndarray:
    """Under-exposure: ``y = e·x^γ``, with shot noise at ``e·peak`` photons and read noise σ_r.

    The photon count scales with the exposure, so darker frames are relatively noisier, as on a sensor.
    """
    y = exposure * np.power(np.clip(image.astype(np.float64), 0, 1), gamma)
    photons = peak * exposure
    y = rng.poisson(y / exposure * photons) / photons * exposure
    return _finish(y + rng.normal(0.0, read_sigma, y.shape))


def transmission(depth: np.ndarray, beta: float) -> np.ndarray:
    """``t = exp(−β·d)``: the fraction of scene radiance that reaches the camera through depth ``d`` metres."""
    return np.exp(-float(beta) * depth.astype(np.float64))


def haze(image: np.ndarray, depth: np.ndarray, beta: float, airlight: np.ndarray | float) -> np.ndarray:
    """Koschmieder's scattering model ``I = J·t + A·(1 − t)``, ``t = exp(−β·d)``; β = 0 is the identity."""
    if beta < 0:
        raise ValueError(f"haze beta must be >= 0, got {beta}")
    if beta == 0:
        return image.astype(np.float32, copy=True)
    t = transmission(depth, beta)[..., None]
    a = np.broadcast_to(np.asarray(airlight, np.float64), (3,))
    return _finish(image * t + a * (1.0 - t))


def rain(image: np.ndarray, density: float, length: float, angle_deg: float, veil: float,
         rng: np.random.Generator, brightness: float = 0.85) -> np.ndarray:
    """Rain: drops at ``density`` per pixel smeared along a slanted line (streak layer ``S`` in [0,1]),
    screen-blended ``1 − (1 − I)(1 − S)``, then a veil ``I·(1 − v) + v·A`` with a grey airlight."""
    h, w = image.shape[:2]
    drops = (rng.random((h, w)) < density).astype(np.float32) * rng.uniform(0.5, 1.0, (h, w)).astype(np.float32)
    drops = cv2.GaussianBlur(drops, (0, 0), 0.6)
    streaks = convolve(drops, line_kernel(length, angle_deg)) * length * 0.9
    s = np.clip(streaks * brightness, 0, 1)[..., None]
    out = 1.0 - (1.0 - image) * (1.0 - s)
    return _finish(out * (1.0 - veil) + veil * 0.8)


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """Encode to JPEG at ``quality`` (1..100) with OpenCV and decode again."""
    q = int(round(quality))
    if not 1 <= q <= 100:
        raise ValueError(f"JPEG quality must be 1..100, got {quality}")
    u8 = to_uint8(image)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(u8, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, q])
    if not ok:  # pragma: no cover - libjpeg does not fail on a valid array
        raise RuntimeError("JPEG encoding failed")
    dec = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return dec.astype(np.float32) / np.float32(255.0)


def to_uint8(image: np.ndarray) -> np.ndarray:
    """float [0,1] → uint8 with rounding."""
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)


# --- camera-motion blur from consecutive poses ---------------------------------------------------------------
def _slerp_rotation(r: np.ndarray, t: float) -> np.ndarray:
    """``R^t`` by the axis-angle (Rodrigues) map: the rotation a fraction ``t`` of the way along ``R``."""
    rvec, _ = cv2.Rodrigues(r)
    out, _ = cv2.Rodrigues(rvec * t)
    return out


def camera_motion_blur(image: np.ndarray, depth: np.ndarray, K: np.ndarray, pose: np.ndarray,
                       next_pose: np.ndarray, exposure: float = 0.5, steps: int = 12) -> np.ndarray:
    """Blur from the camera's own motion during the exposure, ``B(p) = 1/N Σ_i I(p + f_{t_i}(p))``.

    The relative motion ``T = next_pose⁻¹ · pose`` (camera-to-world poses, OpenCV axes) is interpolated
    (rotation by axis-angle scaling, translation linearly) at ``t_i ∈ [0, exposure]``; each pixel is
    back-projected with its depth, moved by ``T(t_i)`` and re-projected, giving the per-pixel flow
    ``f_t``. The image is sampled along that flow and averaged: near objects and rotations smear more,
    exactly as a rolling exposure of a moving camera does (occlusions during the exposure are ignored).
    """
    if not 0 < exposure <= 1:
        raise ValueError(f"exposure (fraction of the frame interval) must be in (0, 1], got {exposure}")
    h, w = image.shape[:2]
    if depth.shape != (h, w):
        raise ValueError(f"depth must be [H,W] = {[h, w]} like the image, got {list(depth.shape)}")
    K = np.asarray(K, np.float64)
    rel = np.linalg.inv(np.asarray(next_pose, np.float64)) @ np.asarray(pose, np.float64)
    d = depth.astype(np.float64).copy()
    valid = d > 0
    d[~valid] = d[valid].max() if valid.any() else 1.0
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    pts = rays * d.ravel()
    acc = np.zeros_like(image, dtype=np.float64)
    for t in np.linspace(0.0, exposure, steps):
        r_t = _slerp_rotation(rel[:3, :3], t)
        q = r_t @ pts + rel[:3, 3:4] * t
        z = np.maximum(q[2], 1e-6)
        proj = K @ (q / z)
        mx = proj[0].reshape(h, w).astype(np.float32)
        my = proj[1].reshape(h, w).astype(np.float32)
        acc += cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return _finish(acc / steps)


# --- severity + seed -> a degraded image ---------------------------------------------------------------------
def prior_depth(h: int, w: int, near: float = 2.0, far: float = 20.0) -> np.ndarray:
    """A depth prior for images without depth: a ground plane, ``near`` at the bottom row to ``far`` at the
    top (inverse depth linear in the row), used only by ``haze`` when no depth is given."""
    rows = np.linspace(1.0 / far, 1.0 / near, h, dtype=np.float64)
    return np.repeat((1.0 / rows)[:, None], w, axis=1).astype(np.float32)


def haze_beta(depth: np.ndarray, k: float) -> float:
    """β such that the optical depth at the median valid depth is ``k``: ``β = k / median(d)``."""
    valid = depth[depth > 0]
    if valid.size == 0:
        raise ValueError("haze needs a depth map with some valid (> 0) pixels")
    return float(k / np.median(valid))


def _fill_invalid(depth: np.ndarray) -> np.ndarray:
    """Invalid depth (0) counts as the farthest valid depth: sky and out-of-range pixels are hazed most."""
    d = depth.astype(np.float32).copy()
    valid = d > 0
    if valid.any():
        d[~valid] = d[valid].max()
    return d


def degradation_params(kind: str, severity: int, seed: int, shape: tuple[int, int],
                       depth: np.ndarray | None = None) -> dict[str, Any]:
    """The exact parameters ``degrade`` uses (severity table + the kind's seeded random draws), for ``meta``."""
    p: dict[str, Any] = check_severity(kind, severity)
    draw = get_kind(kind).draw
    if draw is not None:
        p.update(draw(np.random.default_rng([int(seed), 7]), shape, depth, p))
    return p


def haze_depth(depth: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    """The depth ``haze`` works on: the sample's with invalid pixels at the farthest depth, or the prior."""
    return _fill_invalid(depth) if depth is not None else prior_depth(*shape)


def degrade(image: np.ndarray, kind: str, severity: int, seed: int, depth: np.ndarray | None = None
            ) -> np.ndarray:
    """Degrade an RGB float image ``[H,W,3]`` in [0,1] by ``kind`` at ``severity`` 1..5, deterministically
    from ``seed``. ``depth`` (metres, ``[H,W]``, 0 invalid) is used by ``haze``; without it a ground-plane
    prior (:func:`prior_depth`) stands in. Returns float32 ``[H,W,3]`` in [0,1]."""
    x = check_image(image)
    if depth is not None:
        depth = np.asarray(depth)
        if depth.ndim == 3 and depth.shape[0] == 1:
            depth = depth[0]
        if depth.shape != x.shape[:2]:
            raise ValueError(f"depth must be [H,W] = {list(x.shape[:2])} like the image, got {list(depth.shape)}")
    p = degradation_params(kind, severity, seed, x.shape[:2], depth)
    return get_kind(kind).apply(x, p, np.random.default_rng([int(seed), 11]), depth)


def degrade_sample(sample: dict[str, Any], kind: str, severity: int, seed: int,
                   next_pose: np.ndarray | None = None) -> dict[str, Any]:
    """Degrade a sample of the sample contract (``image`` float32 ``[3,H,W]``); depth, K, pose unchanged.

    ``meta["degradation"]`` records kind, severity, seed and the exact parameters. With ``kind ==
    "motion_blur"`` and a ``next_pose`` (the next frame's camera-to-world pose) on a sample that has
    ``depth``, ``K`` and ``pose``, the blur is the camera-motion blur of :func:`camera_motion_blur` with the
    exposure fraction ``severity / 5`` (else the random line kernel). Returns a new sample dict.
    """
    if not isinstance(sample, dict) or "image" not in sample:
        raise ValueError("degrade_sample expects a sample dict with an 'image' [3,H,W]")
    img = _as_numpy(sample["image"])
    if img.ndim != 3 or img.shape[0] != 3:
        raise ValueError(f"sample['image'] must be [3,H,W], got {list(img.shape)}")
    hwc = np.ascontiguousarray(img.transpose(1, 2, 0))
    depth = _as_numpy(sample["depth"])[0] if sample.get("depth") is not None else None
    check_severity(kind, severity)
    record: dict[str, Any]
    if kind == "motion_blur" and next_pose is not None:
        missing = [k for k in ("depth", "K", "pose") if sample.get(k) is None]
        if missing:
            raise ValueError(f"camera-motion blur needs the sample's {missing}")
        exposure = severity / 5.0
        out = camera_motion_blur(check_image(hwc), depth, _as_numpy(sample["K"]), _as_numpy(sample["pose"]),
                                 _as_numpy(next_pose), exposure=exposure)
        record = {"model": "camera_motion", "exposure": exposure}
    else:
        out = degrade(hwc, kind, severity, seed, depth=depth)
        record = degradation_params(kind, severity, seed, hwc.shape[:2], depth)
    new = dict(sample)
    new["image"] = _like(sample["image"], np.ascontiguousarray(out.transpose(2, 0, 1)))
    meta = copy.deepcopy(sample.get("meta", {}))
    meta["degradation"] = {"kind": kind, "severity": int(severity), "seed": int(seed), "params": record}
    new["meta"] = meta
    return new


def _as_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def _like(ref: Any, arr: np.ndarray) -> Any:
    if hasattr(ref, "detach"):
        import torch

        return torch.from_numpy(arr.astype(np.float32))
    return arr.astype(np.float32)
