"""In-memory rendering of one camera sequence: ``render_sequence`` yields ``Frame`` objects."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

from .camera import intrinsics
from .render import Renderer
from .effects import (WORLDS, apply_effects, check_rich_parts, draw_effects, draw_fx_over_width, keep_parts,
                      photo_rng, world_rng)
from .photos import with_photo_textures
from .layouts import make_scene
from .scenes import _SCENE_CODE, SCENES, Scene

MIN_SIZE, MAX_SIZE = 8, 4096


@dataclass
class Frame:
    """One rendered frame: uint8 RGB (H, W, 3), float32 z-depth in metres (0 = invalid), uint16 instance ids
    (0 = background), intrinsics ``K`` (3, 3), camera-to-world ``pose`` (4, 4, OpenCV camera axes), and the
    class of each instance id visible in the frame."""

    rgb: np.ndarray
    depth: np.ndarray
    instances: np.ndarray
    K: np.ndarray
    pose: np.ndarray
    instance_classes: dict[int, str] = field(default_factory=dict)
    scene: str = "indoor"
    sequence: int = 0
    index: int = 0
    effects: dict[str, float] | None = None  # the rich world's camera effects of this frame

    @property
    def name(self) -> str:
        return sample_name(self.scene, self.sequence, self.index)


def sample_name(scene: str, sequence: int, frame: int) -> str:
    """``{scene}_s{sequence:03d}_f{frame:04d}``."""
    return f"{scene}_s{sequence:03d}_f{frame:04d}"


def check_size(size) -> tuple[int, int]:
    """Validate an ``(H, W)`` size: two integers in [8, 4096]."""
    try:
        H, W = size
        ok = all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in (H, W))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"size must be (height, width) as two integers, got {size!r}")
    if not (MIN_SIZE <= H <= MAX_SIZE and MIN_SIZE <= W <= MAX_SIZE):
        raise ValueError(f"size (height, width) = ({H}, {W}) must lie in [{MIN_SIZE}, {MAX_SIZE}] per side")
    return int(H), int(W)


def check_int(name: str, value, minimum: int) -> int:
    """``value`` as an ``int`` if it is an integer (not a bool) ``>= minimum``; else a ``ValueError`` naming it."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class SequenceRenderer:
    """Scene ``sequence`` of ``seed`` with its camera path; ``frame(i)`` renders frame ``i`` on its own
    (frames do not depend on each other, so a sequence can be resumed anywhere)."""

    def __init__(self, scene: str, frames: int, size: tuple[int, int], seed: int, sequence: int = 0,
                 world: str = "basic", rich_parts: Sequence[str] | None = None, floor_views: bool = False):
        if scene not in SCENES:
            raise ValueError(f"scene must be one of {SCENES}, got {scene!r}")
        if world not in WORLDS:
            raise ValueError(f"world must be one of {WORLDS}, got {world!r}")
        self.rich_parts = check_rich_parts(rich_parts)
        if self.rich_parts is not None and world != "rich":
            raise ValueError(f"rich_parts {list(self.rich_parts)} needs world='rich', got world={world!r}")
        self.world = world
        self.kind = scene
        self.frames = check_int("frames", frames, 1)
        self.size = check_size(size)
        self.seed = check_int("seed", seed, 0)
        self.sequence = check_int("sequence", sequence, 0)
        self.scene: Scene = make_scene(scene, self.seed, self.sequence, self.frames, floor_views)
        fx_over_width = self.scene.fx_over_width
        if world == "rich":  # the sequence's own field of view (effects module) and photo textures (photos)
            drawn = draw_fx_over_width(world_rng(self.seed, self.sequence, _SCENE_CODE[scene]), scene, fx_over_width)
            if self._keeps("fov"):
                fx_over_width = drawn
            if self._keeps("photos"):
                self.scene = with_photo_textures(self.scene, photo_rng(self.seed, self.sequence, _SCENE_CODE[scene]))
        self.K = intrinsics(self.size, fx_over_width)
        self.renderer = Renderer(self.scene, self.K, self.size)

    def _keeps(self, part: str) -> bool:
        return self.rich_parts is None or part in self.rich_parts

    def pose(self, i: int) -> np.ndarray:
        return self.scene.path.pose(i)

    def frame(self, i: int) -> Frame:
        if not 0 <= i < self.frames:
            raise IndexError(f"frame {i} outside [0, {self.frames})")
        pose = self.pose(i)
        out = self.renderer.render(pose)
        ids = np.unique(out.instances)
        classes = {int(k): self.scene.instance_classes[int(k)] for k in ids if k != 0}
        rgb, effects = out.rgb, None
        if self.world == "rich":
            rng = world_rng(self.seed, self.sequence, _SCENE_CODE[self.kind], i)
            effects = keep_parts(draw_effects(rng), self.rich_parts)
            rgb = apply_effects(rgb, effects, rng)
        return Frame(rgb, out.depth, out.instances, self.K.copy(), pose, classes, self.kind, self.sequence, i,
                     None if effects is None else effects.to_dict())

    def __iter__(self) -> Iterator[Frame]:
        for i in range(self.frames):
            yield self.frame(i)


def render_sequence(
    scene: str = "indoor", frames: int = 8, size: tuple[int, int] = (192, 256), seed: int = 0, sequence: int = 0,
    world: str = "basic", rich_parts: Sequence[str] | None = None,
) -> Iterator[Frame]:
    """Render ``frames`` frames of a camera moving smoothly through scene ``sequence`` of ``seed``.

    Deterministic: the same arguments give identical frames; scenes of different seeds (or sequences) are
    drawn independently.
    """
    return iter(SequenceRenderer(scene, frames, size, seed, sequence, world, rich_parts))
