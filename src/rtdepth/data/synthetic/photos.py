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
import numpy as np

from .photo_bank import PHOTO_SIZE, PHOTOS, photo_bank, sample_photo  # noqa: F401 - the bank, re-exported here
from .scenes import Scene
from .textures import PHOTO, ROAD, Material, MaterialTable

#: share of a rich scene's materials that become photo materials (the road keeps its markings)
PHOTO_SHARE = 0.35
#: metres per photo tile, log-uniform, per scene kind
PHOTO_SCALE = {"indoor": (0.25, 2.5), "outdoor": (0.8, 10.0)}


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
