"""Procedural surface textures, evaluated in surface coordinates (metres) so they move with the geometry.

Each material has a pattern, two colours ``c0``/``c1`` (linear RGB in [0, 1]), a ``scale`` (metres per
pattern period) and a pattern-specific ``aux``. Patterns give a blend ``f`` between the colours (or a colour
directly); every pattern is then modulated by fractal noise, ``albedo · (1 − g + 2g·n)`` with ``n`` in [0, 1]
and ``g`` the material's ``grain``:

=========  ===================================================================================
pattern    definition (``u``, ``v`` surface coordinates in metres)
=========  ===================================================================================
solid      ``c0``
noise      ``mix(c0, c1, n(u/scale, v/scale))``
checker    ``(⌊u/scale⌋ + ⌊v/scale⌋) mod 2``
stripes    ``frac(u/scale) < aux`` (stripes run along v)
wood       boards of width ``aux`` along u, each tinted by a hash of its index, with noise-warped grain
brick      running bond: brick height ``scale``, length ``aux``, odd rows offset by half a brick, mortar c1
tiles      square tiles of side ``scale`` with grout of relative width ``aux`` (c1), hashed tile tints
facade     wall c0 with a window grid: spacing ``scale`` along u, storey height ``aux`` along v, glass c1
road       asphalt c0 with white markings c1: dashed centre line at v = 0, solid edge lines at |v| = aux
photo      a real photograph (``photos``: photo ``aux``, one tile per ``scale`` metres, mirrored) times c0
=========  ===================================================================================

The noise is one tileable 256×256 fractal texture (1/f spectrum), made once from a fixed seed, sampled
bilinearly: ``n(x, y)`` with one texel per unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOLID, NOISE, CHECKER, STRIPES, WOOD, BRICK, TILES, FACADE, ROAD, PHOTO = range(10)
PATTERN_NAMES = ("solid", "noise", "checker", "stripes", "wood", "brick", "tiles", "facade", "road", "photo")

_NOISE_SIZE = 256
TEXELS_PER_METRE = 24.0  # fine detail of the grain noise


def _make_noise(size: int = _NOISE_SIZE, seed: int = 20240607, beta: float = 1.7) -> np.ndarray:
    """Tileable fractal noise in [0, 1]: white noise filtered by ``|k|^(−beta)`` in Fourier space."""
    rng = np.random.Generator(np.random.PCG64(seed))
    white = rng.standard_normal((size, size))
    k = np.fft.fftfreq(size) * size
    kk = np.sqrt(k[:, None] ** 2 + k[None, :] ** 2)
    kk[0, 0] = 1.0
    spec = np.fft.fft2(white) / kk**beta
    spec[0, 0] = 0.0
    field = np.real(np.fft.ifft2(spec))
    lo, hi = np.percentile(field, [1.0, 99.0])
    return np.clip((field - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


_NOISE = _make_noise().ravel()


def noise(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear sample of the tileable noise at texel coordinates ``(x, y)`` (periodic in 256)."""
    x = np.asarray(x, dtype=np.float32)
    y = np.asarray(y, dtype=np.float32)
    xf = np.floor(x)
    yf = np.floor(y)
    fx = x - xf
    fy = y - yf
    m = _NOISE_SIZE - 1
    i0 = xf.astype(np.int64) & m
    j0 = yf.astype(np.int64) & m
    i1 = (i0 + 1) & m
    j1 = (j0 + 1) & m
    r0 = i0 * _NOISE_SIZE
    r1 = i1 * _NOISE_SIZE
    a = _NOISE[r0 + j0]
    b = _NOISE[r1 + j0]
    c = _NOISE[r0 + j1]
    d = _NOISE[r1 + j1]
    top = a + (b - a) * fx
    bot = c + (d - c) * fx
    return top + (bot - top) * fy


def cell_hash(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) for integer cells ``(i, j)``."""
    h = (np.asarray(i, dtype=np.int64) * 73856093) ^ (np.asarray(j, dtype=np.int64) * 19349663)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return ((h & 0xFFFF).astype(np.float32)) / np.float32(65536.0)


@dataclass(frozen=True)
class Material:
    """A procedural material; see the module docstring for what ``scale`` and ``aux`` mean per pattern."""

    pattern: int
    c0: tuple[float, float, float]
    c1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    aux: float = 0.5
    grain: float = 0.12


class MaterialTable:
    """Materials packed into arrays for vectorised evaluation."""

    def __init__(self, materials: list[Material]):
        if not materials:
            raise ValueError("a scene needs at least one material")
        for i, m in enumerate(materials):
            if not 0 <= m.pattern < len(PATTERN_NAMES):
                raise ValueError(f"material {i}: unknown pattern {m.pattern}")
            if m.scale <= 0:
                raise ValueError(f"material {i}: scale must be > 0, got {m.scale}")
        self.materials = list(materials)
        self.pattern = np.array([m.pattern for m in materials], dtype=np.int32)
        self.c0 = np.array([m.c0 for m in materials], dtype=np.float32)
        self.c1 = np.array([m.c1 for m in materials], dtype=np.float32)
        self.scale = np.array([m.scale for m in materials], dtype=np.float32)
        self.aux = np.array([m.aux for m in materials], dtype=np.float32)
        self.grain = np.array([m.grain for m in materials], dtype=np.float32)

    def __len__(self) -> int:
        return len(self.materials)


def _frac(x: np.ndarray) -> np.ndarray:
    return x - np.floor(x)


def _blend(mat: np.ndarray, table: MaterialTable, u, v, pattern: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Blend factor ``f`` (N,) for one pattern, and an optional per-pixel brightness factor."""
    s = table.scale[mat]
    a = table.aux[mat]
    if pattern == SOLID:
        return np.zeros_like(u), None
    if pattern == NOISE:
        n = noise(u / s * 8.0, v / s * 8.0)
        return np.clip((n - 0.25) * 2.0, 0.0, 1.0), None
    if pattern == CHECKER:
        return ((np.floor(u / s) + np.floor(v / s)) % 2.0).astype(np.float32), None
    if pattern == STRIPES:
        return (_frac(u / s) < a).astype(np.float32), None
    if pattern == WOOD:
        board = np.floor(v / a)
        tint = cell_hash(board, board * 7 + 3)
        warp = noise(u * 1.5, v * 20.0)
        grain = 0.5 + 0.5 * np.sin(2.0 * np.pi * (v / s * 6.0 + 2.5 * warp + 9.0 * tint))
        f = 0.55 * grain + 0.45 * tint
        gap = _frac(v / a) < 0.04
        return np.where(gap, 1.0, f * 0.7).astype(np.float32), np.where(gap, 0.55, 1.0).astype(np.float32)
    if pattern == BRICK:
        row = np.floor(v / s)
        uu = u / a + 0.5 * (row % 2.0)
        col = np.floor(uu)
        mortar = (_frac(v / s) < 0.12) | (_frac(uu) < 0.05)
        tint = 0.8 + 0.4 * cell_hash(col, row)
        return mortar.astype(np.float32), np.where(mortar, 1.0, tint).astype(np.float32)
    if pattern == TILES:
        fu = _frac(u / s)
        fv = _frac(v / s)
        grout = (fu < a) | (fv < a)
        tint = 0.88 + 0.24 * cell_hash(np.floor(u / s), np.floor(v / s))
        return grout.astype(np.float32), np.where(grout, 1.0, tint).astype(np.float32)
    if pattern == FACADE:
        fu = _frac(u / s)
        fv = _frac(v / a)
        win = (fu > 0.25) & (fu < 0.75) & (fv > 0.3) & (fv < 0.82) & (v > 1.0)
        frame = (fu > 0.22) & (fu < 0.78) & (fv > 0.27) & (fv < 0.85) & (v > 1.0) & ~win
        lit = 0.6 + 0.8 * cell_hash(np.floor(u / s), np.floor(v / a))
        bright = np.where(win, lit, np.where(frame, 1.35, 1.0))
        return win.astype(np.float32), bright.astype(np.float32)
    if pattern == ROAD:
        av = np.abs(v)
        centre = (av < 0.07) & (_frac(u / 6.0) < 0.5)
        edge = np.abs(av - a) < 0.08
        mark = centre | edge
        return mark.astype(np.float32), None
    raise ValueError(f"unknown pattern {pattern}")


def albedo(table: MaterialTable, mat: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Albedo (N, 3) float32 of pixels with material indices ``mat`` at surface coordinates ``(u, v)``."""
    mat = np.asarray(mat)
    u = np.asarray(u, dtype=np.float32)
    v = np.asarray(v, dtype=np.float32)
    if not (mat.shape == u.shape == v.shape and mat.ndim == 1):
        raise ValueError(f"albedo expects equal 1-D mat, u, v; got {mat.shape}, {u.shape}, {v.shape}")
    f = np.zeros(mat.size, dtype=np.float32)
    bright = np.ones(mat.size, dtype=np.float32)
    pat = table.pattern[mat]
    present = np.bincount(pat, minlength=len(PATTERN_NAMES))
    for p in np.nonzero(present)[0]:
        if p == SOLID or p == PHOTO:  # PHOTO: a colour, not a blend (below)
            continue
        if present[p] == mat.size:
            f, b = _blend(mat, table, u, v, int(p))
            if b is not None:
                bright = b
            continue
        idx = np.nonzero(pat == p)[0]
        fp, bp = _blend(mat[idx], table, u[idx], v[idx], int(p))
        f[idx] = fp
        if bp is not None:
            bright[idx] = bp
    g = table.grain[mat]
    n = noise(u * TEXELS_PER_METRE, v * TEXELS_PER_METRE)
    mod = (1.0 - g + 2.0 * g * n) * bright
    c0 = table.c0[mat]
    col = (c0 + (table.c1[mat] - c0) * f[:, None]) * mod[:, None]
    if present[PHOTO]:  # only the rich world makes photo materials (``photos.with_photo_textures``)
        from .photo_bank import sample_photo

        idx = np.nonzero(pat == PHOTO)[0]
        m = mat[idx]
        s = table.scale[m]
        col[idx] = sample_photo(table.aux[m].astype(np.int64), u[idx] / s, v[idx] / s) * c0[idx] * mod[idx, None]
    return col
