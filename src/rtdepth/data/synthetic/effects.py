"""Camera effects and camera variation of the ``rich`` synthetic world (``render_dataset(world="rich")``).

The ``basic`` world renders every sequence with one field of view and a perfect camera. A real camera adds,
in the order light meets them: lens blur (Gaussian PSF, σ px), vignetting (gain ``1 − v·r²``, r the
distance to the centre over the half-diagonal), exposure (a gain on linear intensity, linear = encoded^2.2),
sensor noise (shot noise with variance ∝ intensity plus read noise, ``σ_s·√I`` and ``σ_r``), the tone curve
(encoded = linear^(1/(2.2·γ))) and JPEG compression at quality q. :func:`draw_effects` draws one set per
frame from its own generator, :func:`apply_effects` applies them to a uint8 RGB image (depth is untouched:
these change what the camera records, not the scene).

The rich world also draws each sequence's horizontal field of view (indoor 50–90°, outdoor the KITTI one
±20 % in focal length), so that models see many focal lengths (what the canonical-camera transform,
``rtdepth.models.canonical``, needs to learn metric scale across cameras).

Generators: ``SeedSequence([seed, sequence, scene code, 7919])`` for the camera of a sequence and
``[…, 7919, frame]`` for a frame's effects, streams disjoint from the scene's, so the scene layout of a
sequence is the same in both worlds and every frame is a pure function of its arguments. The rich world
also gives about a third of a scene's materials real photographs as textures (``photos``, their own stream
``[seed, sequence, scene code, 6007]``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from .camera import fx_over_width_for_hfov

WORLDS = ("basic", "rich")
#: the rich world's changes, each of which can be kept alone (``rich_parts``) to measure what it does:
#: the sequence's field of view, photo textures, and the per-frame camera effects
RICH_PARTS = ("fov", "photos", "blur", "vignette", "exposure", "noise", "tone", "jpeg")
_STREAM = 7919
_PHOTO_STREAM = 6007
INDOOR_HFOV = (50.0, 90.0)
OUTDOOR_FOCAL_JITTER = 0.2


@dataclass(frozen=True)
class CameraEffects:
    blur_sigma: float
    vignette: float
    exposure: float
    shot_noise: float
    read_noise: float
    gamma: float
    jpeg_quality: int

    def to_dict(self) -> dict[str, float]:
        return {k: round(float(v), 4) for k, v in asdict(self).items()}


def world_rng(seed: int, sequence: int, code: int, frame: int | None = None) -> np.random.Generator:
    key = [int(seed), int(sequence), int(code), _STREAM] + ([] if frame is None else [int(frame)])
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(key)))


def photo_rng(seed: int, sequence: int, code: int) -> np.random.Generator:
    """The generator of a rich sequence's photo textures, ``SeedSequence([seed, sequence, code, 6007])``: a
    stream disjoint from the scene's, the camera's and the frames' (``photos.with_photo_textures``)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(sequence), int(code),
                                                                         _PHOTO_STREAM])))


def draw_fx_over_width(rng: np.random.Generator, kind: str, base: float) -> float:
    """The sequence's ``fx / W``: indoor from a horizontal FoV uniform in 50–90°, outdoor ``base·(1 ± 0.2)``."""
    if kind == "indoor":
        hfov = rng.uniform(*INDOOR_HFOV)
        return fx_over_width_for_hfov(hfov)
    return float(base * rng.uniform(1 - OUTDOOR_FOCAL_JITTER, 1 + OUTDOOR_FOCAL_JITTER))


def draw_effects(rng: np.random.Generator) -> CameraEffects:
    """One frame's effects; about a quarter of frames get no blur, no noise or no JPEG each."""
    blur = 0.0 if rng.random() < 0.25 else rng.uniform(0.3, 1.5)
    shot = 0.0 if rng.random() < 0.25 else rng.uniform(0.005, 0.04)
    quality = 100 if rng.random() < 0.25 else int(rng.integers(35, 96))
    return CameraEffects(blur_sigma=float(blur), vignette=float(rng.uniform(0.0, 0.45)),
                         exposure=float(np.exp(rng.uniform(np.log(0.55), np.log(1.6)))), shot_noise=float(shot),
                         read_noise=float(rng.uniform(0.0, 0.01)), gamma=float(rng.uniform(0.8, 1.25)),
                         jpeg_quality=quality)


def check_rich_parts(parts: Sequence[str] | str | None) -> tuple[str, ...] | None:
    """``parts`` as a sorted tuple of ``RICH_PARTS`` names (None: all of them); a ``ValueError`` names an
    unknown one or an empty selection."""
    if parts is None:
        return None
    if isinstance(parts, str):
        parts = [p for p in parts.split(",") if p]
    parts = list(parts)
    if not parts or any(p not in RICH_PARTS for p in parts):
        raise ValueError(f"rich_parts must be a non-empty subset of {RICH_PARTS}, got {parts!r}")
    return tuple(sorted(set(parts), key=RICH_PARTS.index))


def keep_parts(fx: CameraEffects, parts: tuple[str, ...] | None) -> CameraEffects:
    """``fx`` with the effects not in ``parts`` set to their identity (no blur, no vignette, exposure 1, no
    noise, γ 1, no JPEG); ``parts=None`` keeps all. The draws are made in full either way, so a kept effect has
    the same value as in the full rich world."""
    if parts is None:
        return fx
    on = set(parts)
    return CameraEffects(blur_sigma=fx.blur_sigma if "blur" in on else 0.0,
                         vignette=fx.vignette if "vignette" in on else 0.0,
                         exposure=fx.exposure if "exposure" in on else 1.0,
                         shot_noise=fx.shot_noise if "noise" in on else 0.0,
                         read_noise=fx.read_noise if "noise" in on else 0.0,
                         gamma=fx.gamma if "tone" in on else 1.0,
                         jpeg_quality=fx.jpeg_quality if "jpeg" in on else 100)


def apply_effects(rgb: np.ndarray, fx: CameraEffects, rng: np.random.Generator) -> np.ndarray:
    """``rgb`` (uint8 ``[H,W,3]``) as the camera of ``fx`` records it; ``rng`` draws the noise."""
    import cv2

    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"apply_effects: rgb must be uint8 [H,W,3], got {rgb.dtype} {rgb.shape}")
    H, W = rgb.shape[:2]
    lin = (rgb.astype(np.float32) / 255.0) ** 2.2
    if fx.blur_sigma > 0:
        lin = cv2.GaussianBlur(lin, (0, 0), sigmaX=fx.blur_sigma, borderType=cv2.BORDER_REFLECT)
    if fx.vignette > 0:
        y, x = np.mgrid[0:H, 0:W].astype(np.float32)
        r2 = ((x - (W - 1) / 2) ** 2 + (y - (H - 1) / 2) ** 2) / (((W - 1) / 2) ** 2 + ((H - 1) / 2) ** 2)
        lin = lin * (1.0 - fx.vignette * r2)[..., None]
    lin = lin * fx.exposure
    if fx.shot_noise > 0 or fx.read_noise > 0:
        sigma = np.sqrt(fx.shot_noise ** 2 * np.clip(lin, 0, None) + fx.read_noise ** 2)
        lin = lin + sigma * rng.standard_normal(lin.shape).astype(np.float32)
    enc = np.clip(lin, 0.0, 1.0) ** (1.0 / (2.2 * fx.gamma))
    out = np.round(enc * 255.0).astype(np.uint8)
    if fx.jpeg_quality < 100:
        ok, buf = cv2.imencode(".jpg", out[..., ::-1], [int(cv2.IMWRITE_JPEG_QUALITY), int(fx.jpeg_quality)])
        if not ok:
            raise RuntimeError("apply_effects: JPEG encoding failed")
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()
    return out
