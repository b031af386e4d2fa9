"""Scenes: what a scene holds (primitives, materials, instances, background, light, camera path), the class
list; the layouts themselves are in ``indoor`` (rooms) and ``outdoor`` (streets), ``make_scene`` in ``layouts``.

Instance ids (uint16, 0 = background): every surface segment carries an id, *stuff* as well as objects.

- indoor: the floor, the ceiling and each of the four walls have their own id (classes ``floor``,
  ``ceiling``, ``wall``); every table, chair, shelf, box, sphere and cylinder is one instance made of one or
  more primitives. Nothing is background indoors (the room is closed).
- outdoor: the road, each sidewalk and each building are stuff segments (classes ``road``, ``sidewalk``,
  ``building``); cars, trucks, poles (street lamps), trees, pedestrians and traffic signs are objects. The sky
  is background (id 0, depth 0).

Stuff classes are listed in ``STUFF`` (and in ``dataset.json`` as ``"stuff"``) so that the Mask augmentation
can cut out objects only. ``CLASSES`` is one fixed order for both scene kinds (index 0 = background), so class
indices agree between indoor and outdoor datasets.

Scene content respects the depth ranges: rooms are at most 7.5 × 6 × 3.1 m and the camera keeps ≥ 0.45 m from
every surface (z-depth ≥ 0.3 m, ≤ 10 m); streets keep the camera's lane free (z-depth ≥ 2 m in practice) and
pixels beyond 80 m are invalid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import DrivePath, LoopPath, fx_over_width_for_hfov
from .geometry import Primitive, PrimitiveSet, rot_z
from .textures import Material, MaterialTable

CLASSES: tuple[str, ...] = (
    "background",
    "wall", "floor", "ceiling", "table", "chair", "shelf", "box", "sphere", "cylinder",
    "road", "sidewalk", "building", "car", "truck", "pole", "tree", "pedestrian", "traffic_sign",
)
STUFF: tuple[str, ...] = ("wall", "floor", "ceiling", "road", "sidewalk", "building")
INDOOR_OBJECTS: tuple[str, ...] = ("table", "chair", "shelf", "box", "sphere", "cylinder")
OUTDOOR_OBJECTS: tuple[str, ...] = ("car", "truck", "pole", "tree", "pedestrian", "traffic_sign")
SCENES = ("indoor", "outdoor")

# dataset.json ranges and depth PNG scales (KITTI convention outdoors)
DEPTH_RANGE = {"indoor": (0.1, 10.0), "outdoor": (0.5, 80.0)}
DEPTH_SCALE = {"indoor": 1000.0, "outdoor": 256.0}
FX_OVER_WIDTH = {"indoor": fx_over_width_for_hfov(65.0), "outdoor": 721.5377 / 1242.0}  # KITTI fx / W outdoors

CAMERA_CLEARANCE = 0.45  # metres between the indoor camera path and any object footprint or wall
_SCENE_CODE = {"indoor": 1, "outdoor": 2}


@dataclass
class Room:
    """The inside of the box ``[lo, hi]``; faces in the order −x, +x, −y, +y, floor (−z), ceiling (+z)."""

    lo: np.ndarray
    hi: np.ndarray
    face_instance: np.ndarray
    face_material: np.ndarray


@dataclass
class Ground:
    """The plane ``z = 0`` (the road); the sky above it is background."""

    instance: int
    material: int


@dataclass
class PointLight:
    position: np.ndarray
    intensity: float
    ambient: float
    falloff: float  # irradiance ∝ 1 / (1 + (d / falloff)²)


@dataclass
class SunLight:
    direction: np.ndarray  # unit vector towards the sun
    intensity: float
    ambient: float


@dataclass
class Scene:
    """A static scene and the camera path through it."""

    kind: str
    prims: PrimitiveSet
    materials: MaterialTable
    instance_classes: dict[int, str]
    background: Room | Ground
    light: PointLight | SunLight
    path: LoopPath | DrivePath | None  # None for hand-built scenes rendered at given poses
    fx_over_width: float
    min_depth: float
    max_depth: float


def scene_rng(kind: str, seed: int, sequence: int) -> np.random.Generator:
    """The generator of sequence ``sequence`` of seed ``seed``: ``PCG64(SeedSequence([seed, sequence, kind]))``,
    so different seeds (or sequences) give independent scenes."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), int(sequence), _SCENE_CODE[kind]])))


# saturated colours shared by both scene kinds
BRIGHT = [(0.8, 0.2, 0.15), (0.15, 0.45, 0.8), (0.9, 0.7, 0.15), (0.2, 0.65, 0.3), (0.6, 0.3, 0.7), (0.9, 0.5, 0.2)]


class SceneBuilder:
    """Collects primitives, materials and instances while a scene is laid out."""

    def __init__(self) -> None:
        self.prims: list[Primitive] = []
        self.materials: list[Material] = []
        self.classes: dict[int, str] = {}

    def material(self, m: Material) -> int:
        self.materials.append(m)
        return len(self.materials) - 1

    def instance(self, cls: str) -> int:
        if cls not in CLASSES or cls == "background":
            raise ValueError(f"unknown class {cls!r}")
        iid = len(self.classes) + 1
        if iid > 65535:
            raise ValueError("too many instances for uint16 ids")
        self.classes[iid] = cls
        return iid

    def add(self, p: Primitive) -> None:
        self.prims.append(p)


def jitter(rng: np.random.Generator, c, amount: float = 0.06) -> tuple[float, float, float]:
    """Colour ``c`` with each channel scaled by a random factor in ``1 ± amount`` (clipped to [0, 1])."""
    c = np.asarray(c, dtype=np.float64) * (1.0 + rng.uniform(-amount, amount, 3))
    return tuple(float(x) for x in np.clip(c, 0.0, 1.0))


def pick(rng: np.random.Generator, options):
    """One of ``options``, uniformly."""
    return options[int(rng.integers(len(options)))]


def local(center, yaw: float, offset) -> tuple[float, float, float]:
    """World position of ``offset`` given in the frame of an object at ``center`` rotated by ``yaw``."""
    return tuple(np.asarray(center, dtype=np.float64) + rot_z(yaw) @ np.asarray(offset, dtype=np.float64))
