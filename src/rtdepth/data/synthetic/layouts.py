"""``make_scene``: a scene of either kind, from the layouts of :mod:`.indoor` (rooms) and :mod:`.outdoor`
(streets) — above both, so that :mod:`.scenes` (the shared parts they build on) imports neither."""

from __future__ import annotations

from .indoor import make_indoor
from .outdoor import make_outdoor
from .scenes import SCENES, Scene, scene_rng


def make_scene(kind: str, seed: int, sequence: int, frames: int, floor_views: bool = False) -> Scene:
    """Scene ``sequence`` of ``seed`` for ``kind`` ("indoor" or "outdoor"), sized for ``frames`` frames.

    Rooms do not depend on ``frames`` (the camera loop repeats); a street is laid out along the whole drive
    (160 m beyond its last frame), so its layout depends on ``frames``. ``floor_views`` (indoor only): the same
    room with a plain floor and a camera pitched 25–45° down (:func:`.indoor.make_indoor`)."""
    if kind not in SCENES:
        raise ValueError(f"scene must be one of {SCENES}, got {kind!r}")
    if floor_views and kind != "indoor":
        raise ValueError(f"floor_views (pitched-down views over a plain floor) is an indoor option, got scene {kind!r}")
    rng = scene_rng(kind, seed, sequence)
    return make_indoor(rng, frames, floor_views) if kind == "indoor" else make_outdoor(rng, frames)
