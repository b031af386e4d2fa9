"""A folder of colour / depth pairs with one pinhole camera (the slambook / Open3D sample layout)::

    ROOT/color/NAME.png|jpg     colour
    ROOT/depth/NAME.png|pgm     single-channel uint16 depth, metres = value / depth_scale (0 = invalid)

Colour and depth are paired by file stem (``1.png`` ↔ ``1.pgm``); a colour image without a depth file, or a
depth file without a colour image, is an error naming it. Small real RGB-D samples come this way (e.g. five
NYU-like Kinect frames, five ICL-NUIM frames), where there is no dataset-specific layout to read: the
camera is given, ``intrinsics=[fx, fy, cx, cy]`` (required), with ``depth_scale`` (default 1000: mm) and the
valid depth range. A negative ``fy`` (ICL-NUIM's y-up convention) is taken as ``|fy|``: the image rows run
downwards here as everywhere in rtdepth. ``split`` is ``None``/``''`` (all) or ``:START:STOP[:STEP]`` over
the frames in name order (numeric stems sort as numbers). A ``pose.txt`` beside them is not read.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from ..io import DataError
from .common import PathLike, RGBDDataset, Transform, check_positive, check_root, load_rgbd, pinhole
from .sevenscenes import parse_frame_split

COLOR_EXTS = (".png", ".jpg", ".jpeg")
DEPTH_EXTS = (".png", ".pgm")


def _stem_key(stem: str) -> tuple[int, float, str]:
    """Numeric stems in numeric order (``2`` before ``10``), then the rest by name."""
    try:
        return (0, float(stem), stem)
    except ValueError:
        return (1, 0.0, stem)


def _by_stem(folder: Path, exts: Sequence[str], what: str) -> dict[str, Path]:
    files: dict[str, Path] = {}
    for path in sorted(folder.iterdir()):
        if path.is_file() and path.suffix.lower() in exts:
            if path.stem in files:
                raise DataError(f"{folder}: two {what} files named {path.stem!r} ({files[path.stem].name}, {path.name})")
            files[path.stem] = path
    return files


class FramesDataset(RGBDDataset):
    """Colour / depth pairs matched by name, one camera (see the module docstring)."""

    dataset_name = "frames"

    def __init__(self, root: PathLike, split: str | None = None, *, intrinsics: Sequence[float] | None = None,
                 depth_scale: float = 1000.0, min_depth: float = 1e-3, max_depth: float = 10.0,
                 color_dir: str = "color", depth_dir: str = "depth", name: str | None = None,
                 transform: Transform | None = None) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=depth_scale)
        self.root = check_root(root, "frames dataset")
        if intrinsics is None:
            raise ValueError(f"{self.root}: the frames reader needs intrinsics=[fx, fy, cx, cy] (pixels)")
        values = [float(v) for v in intrinsics]
        if len(values) != 4 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"{self.root}: intrinsics must be four finite numbers [fx, fy, cx, cy], got {intrinsics!r}")
        fx, fy, cx, cy = values
        self.K = pinhole(check_positive(fx, "intrinsics fx"), check_positive(abs(fy), "intrinsics fy"), cx, cy)
        self.dataset_name = name or self.root.name
        color, depth = self.root / color_dir, self.root / depth_dir
        for folder, what in ((color, "colour"), (depth, "depth")):
            if not folder.is_dir():
                raise DataError(f"{folder}: no {what} folder (the frames layout is ROOT/{color_dir}/ and ROOT/{depth_dir}/)")
        colours, depths = _by_stem(color, COLOR_EXTS, "colour"), _by_stem(depth, DEPTH_EXTS, "depth")
        lonely = sorted(set(colours) ^ set(depths))
        if lonely:
            side = "colour" if lonely[0] in colours else "depth"
            raise DataError(f"{self.root}: {side} frame {lonely[0]!r} has no partner "
                            f"({len(lonely)} unpaired of {len(set(colours) | set(depths))})")
        if not colours:
            raise DataError(f"{color}: no colour images ({', '.join(COLOR_EXTS)})")
        stems = sorted(colours, key=_stem_key)
        if split and ":" not in split:
            raise ValueError(f"{self.root}: the frames layout has no named splits; use '' (all) or "
                             f"':START:STOP[:STEP]' over its {len(stems)} frames, got {split!r}")
        try:
            _, start, stop, step = parse_frame_split(split or None)
        except ValueError as err:
            raise ValueError(f"{self.root}: {str(err).replace('7-Scenes split', 'frames split')}") from None
        self.items = [(i, s, colours[s], depths[s]) for i, s in list(enumerate(stems))[start:stop:step]]
        if not self.items:
            raise ValueError(f"{self.root}: split {split!r} selects none of its {len(stems)} frames")

    def load(self, item: tuple[int, str, Path, Path]) -> dict[str, Any]:
        frame, stem, rgb_path, depth_path = item
        rgb, depth = load_rgbd(rgb_path, depth_path, self.depth_scale)
        meta = {"depth_scale": self.depth_scale, "frame": frame}
        return self.make(rgb, depth, f"{self.dataset_name}/{stem}", meta=meta, K=self.K.copy())
