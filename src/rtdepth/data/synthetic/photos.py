"""Real photographs as surface textures of the ``rich`` synthetic world (``textures.PHOTO`` materials).

The photographs are the ones scikit-image ships inside its wheel (``skimage.data``; nothing is downloaded):
real surface textures (brick, grass, gravel, the moon's surface) and scenes (a portrait, a cat, a coffee cup,
a rocket, a stained tissue sample, a motorcycle, a camera man, scanned text), so that a model sees natural
image statistics on surfaces instead of only procedural patterns. Each photo is centre-cropped to a square,
resampled to ``PHOTO_SIZE``² (area filter) and converted to linear intensity (``(x/255)^2.2``, the renderer's
convention); grey photos are tinted by the material's colour.

A ``PHOTO`` material with ``aux = k`` and ``scale = s`` maps surface coordinates ``(u, v)`` in metres to the
texel ``(u/s, v/s)`` of photo ``k`` (one photo per ``s`` × ``s`` metres), mirrored at every tile edge so that
tiling shows no seams, sampled bilinearly; the albedo is ``photo · c0`` (then the grain noise of every
material).

:func:`with_photo_textures` turns a random share of a scene's materials into photo materials, drawn from the
rich world's own generator of the sequence, so the scene's layout and the basic world are untouched.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from .scenes import Scene
from .textures import PHOTO, ROAD, Material, MaterialTable

#: (name, ``skimage.data`` loader, colour?) in photo-index order (``Material.aux`` of a PHOTO material)
PHOTOS: tuple[tuple[str, str, bool], ...] = (
    ("brick", "brick", False),
    ("grass", "grass", False),
    ("gravel", "gravel", False),
    ("moon", "moon", False),
    ("camera", "camera", False),
    ("page", "page", False),
    ("text", "text", False),
    ("astronaut", "astronaut", True),
    ("chelsea", "chelsea", True),
    ("coffee", "coffee", True),
    ("rocket", "rocket", True),
    ("immunohistochemistry", "immunohistochemistry", True),
    ("motorcycle", "stereo_motorcycle", True),
)
PHOTO_SIZE = 256
#: share of a rich scene's materials that become photo materials (the road keeps its markings)
PHOTO_SHARE = 0.35
#: metres per photo tile, log-uniform, per scene kind
PHOTO_SCALE = {"indoor": (0.25, 2.5), "outdoor": (0.8, 10.0)}


def _square(img: np.ndarray, size: int) -> np.ndarray:
    import cv2

    h, w = img.shape[:2]
    k = min(h, w)
    y0, x0 = (h - k) // 2, (w - k) // 2
    return cv2.resize(img[y0:y0 + k, x0:x0 + k], (size, size), interpolation=cv2.INTER_AREA)


@lru_cache(maxsize=1)
def photo_bank(size: int = PHOTO_SIZE) -> np.ndarray:
    """Every photo of :data:`PHOTOS` as linear RGB float32 ``[P, size, size, 3]`` in [0, 1] (loaded once)."""
    try:
        import skimage.data as data
    except ImportError as e:  # pragma: no cover - scikit-image is a core dependency of the renderer's rich world
        raise ImportError("the rich synthetic world's photo textures need scikit-image (skimage.data)") from e
    out = np.empty((len(PHOTOS), size, size, 3), np.float32)
    for i, (name, loader, _colour) in enumerate(PHOTOS):
        try:
            img = getattr(data, loader)()
        except Exception as e:  # a missing bundled file would make skimage try a download
            raise RuntimeError(f"photo texture {name!r}: skimage.data.{loader}() failed ({e})") from e
        if isinstance(img, tuple):  # stereo_motorcycle: (left, right, disparity)
            img = img[0]
        img = np.asarray(img)
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        img = _square(np.ascontiguousarray(img[..., :3]).astype(np.uint8), size)
        out[i] = (img.astype(np.float32) / 255.0) ** 2.2
    return out


def _mirror(t: np.ndarray, n: int) -> np.ndarray:
    """Texel coordinate ``t`` (in photo widths) mirrored into [0, n − 1]: period 2, reflected every tile."""
    m = t - 2.0 * np.floor(t / 2.0)  # [0, 2)
    m = np.where(m > 1.0, 2.0 - m, m)
    return m * (n - 1)


def sample_photo(index: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear, mirrored-repeat sample (N, 3) of photos ``index`` (N,) at ``(x, y)`` in photo widths."""
    bank = photo_bank()
    n = bank.shape[1]
    index = np.asarray(index, dtype=np.int64)
    if index.size and (index.min() < 0 or index.max() >= len(bank)):
        raise ValueError(f"photo index must lie in [0, {len(bank)}), got {index.min()}..{index.max()}")
    px = _mirror(np.asarray(x, dtype=np.float32), n)
    py = _mirror(np.asarray(y, dtype=np.float32), n)
    i0 = np.minimum(np.floor(px).astype(np.int64), n - 2)
    j0 = np.minimum(np.floor(py).astype(np.int64), n - 2)
    fx = (px - i0)[:, None]
    fy = (py - j0)[:, None]
    a = bank[index, j0, i0]
    b = bank[index, j0, i0 + 1]
    c = bank[index, j0 + 1, i0]
    d = bank[index, j0 + 1, i0 + 1]
    top = a + (b - a) * fx
    bot = c + (d - c) * fx
    return top + (bot - top) * fy


def photo_material(rng: np.random.Generator, kind: str) -> Material:
    """A random photo material for a scene of ``kind``: photo, tile size (metres) and tint."""
    k = int(rng.integers(len(PHOTOS)))
    lo, hi = PHOTO_SCALE[kind]
    scale = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    if PHOTOS[k][2]:  # colour photo: a mild grey-ish gain
        tint = np.clip(rng.uniform(0.6, 1.0) * (1.0 + rng.uniform(-0.1, 0.1, 3)), 0.0, 1.0)
    else:  # grey photo: a random colour
        tint = rng.uniform(0.3, 1.0, 3)
    return Material(PHOTO, tuple(float(c) for c in tint), scale=scale, aux=float(k), grain=0.04)


def with_photo_textures(scene: Scene, rng: np.random.Generator, share: float = PHOTO_SHARE) -> Scene:
    """``scene`` with each material (but the road's) replaced by a photo material with probability ``share``.

    Draws exactly two numbers from ``rng`` per material, so which materials change does not depend on the
    draws of the others; geometry, instances, light and camera path are the scene's own."""
    if not 0.0 <= share <= 1.0:
        raise ValueError(f"share must lie in [0, 1], got {share}")
    mats = []
    for m in scene.materials.materials:
        swap = rng.random() < share
        sub = np.random.Generator(np.random.PCG64(int(rng.integers(2**63))))
        mats.append(photo_material(sub, scene.kind) if swap and m.pattern != ROAD else m)
    return dataclasses.replace(scene, materials=MaterialTable(mats))
