"""Synthetic RGB-D scenes: the embedded default dataset and the source of test fixtures.

A procedural NumPy ray caster renders furnished rooms (``indoor``, 0.3–10 m) and streets (``outdoor``, up to
80 m) from analytic primitives (boxes, ellipsoids, capped cylinders) with procedural textures, Lambertian
shading and ray-traced shadows, seen by a camera moving smoothly through the scene. Each frame has exact
z-depth, instance ids with class names, pinhole intrinsics and a camera-to-world pose (OpenCV camera axes).

- ``render_sequence(scene, frames, size, seed)`` yields ``Frame`` objects in memory;
- ``render_dataset(out, ...)`` writes the folder layout (see ``writer``) that the ``folder`` reader reads;
- ``rtdepth synth OUT --scene indoor|outdoor --sequences S --frames N --size 256x192 --seed K``.

Modules: ``geometry`` (primitives, intersections), ``textures``, ``scenes`` (layouts, classes), ``camera``
(intrinsics, trajectories), ``render`` (ray casting, shading, shadows), ``sequence``, ``writer``.
"""

from .layouts import make_scene
from .scenes import CLASSES, DEPTH_RANGE, DEPTH_SCALE, INDOOR_OBJECTS, OUTDOOR_OBJECTS, SCENES, STUFF
from .sequence import Frame, SequenceRenderer, check_size, render_sequence, sample_name
from .writer import dataset_info, render_dataset, split_sequences

__all__ = [
    "CLASSES",
    "DEPTH_RANGE",
    "DEPTH_SCALE",
    "Frame",
    "INDOOR_OBJECTS",
    "OUTDOOR_OBJECTS",
    "SCENES",
    "STUFF",
    "SequenceRenderer",
    "check_size",
    "dataset_info",
    "make_scene",
    "render_dataset",
    "render_sequence",
    "sample_name",
    "split_sequences",
]
