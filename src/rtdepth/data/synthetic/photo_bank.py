"""The photo bank of the rich synthetic world: scikit-image's bundled photographs as linear-RGB tiles, and
their bilinear, mirrored-repeat sampling (what ``textures.shade`` calls for a ``PHOTO`` material; see
:mod:`.photos` for how scenes get photo materials)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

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
