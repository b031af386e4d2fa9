"""DIML/CVL RGB-D, indoor release (Kinect v2), in its published layout::

    ROOT/[indoor/]{train,test}/{HR,LR}/<scene>/color/<stem>_c.png
    ROOT/[indoor/]{train,test}/{HR,LR}/<scene>/depth_filled/<stem>_depth_filled.png   (uint16 mm)

HR frames are 1344×756, LR 512×288 (the loaders of ZoeDepth and others read exactly these paths). Depth
metres = value / ``depth_scale`` (default 1000), 0 = invalid. ``depth_folder`` picks another depth folder
of the same naming (``<scene>/<depth_folder>/<stem>_<depth_folder>.png``).

``root`` may be the dataset root (with ``train``/``test``, optionally under ``indoor/``), one split folder
(holding ``HR``/``LR``) or one resolution folder (holding the scenes). ``split="train"|"test"`` picks that
split; ``split=None`` reads every split present. The release publishes no per-frame intrinsics, so
samples carry no ``K``. The outdoor release (stereo disparity with confidence maps) is not read here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io import DataError
from .common import PathLike, RGBDDataset, Transform, check_root, load_rgbd

SPLITS = ("train", "test")
RESOLUTIONS = ("HR", "LR")


@dataclass(frozen=True)
class DimlItem:
    name: str
    rgb: Path
    depth: Path
    scene: str
    split: str


class DimlDataset(RGBDDataset):
    """DIML/CVL indoor frames; see the module docstring for the layout."""

    dataset_name = "diml"

    def __init__(
        self,
        root: PathLike,
        split: str | None = None,
        *,
        resolution: str = "HR",
        depth_folder: str = "depth_filled",
        depth_scale: float = 1000.0,
        min_depth: float = 1e-3,
        max_depth: float = 10.0,
        transform: Transform | None = None,
    ) -> None:
        super().__init__(transform=transform, min_depth=min_depth, max_depth=max_depth, depth_scale=depth_scale)
        self.root = check_root(root, "DIML root folder")
        if resolution not in RESOLUTIONS:
            raise ValueError(f"resolution must be one of {RESOLUTIONS}, got {resolution!r}")
        self.resolution = resolution
        self.depth_folder = depth_folder
        self.split = split
        self.items = [item for label, folder in self._scene_roots(split) for item in self._scan(folder, label)]
        if not self.items:
            raise DataError(f"{self.root}: no DIML frames <scene>/color/*_c.png found (resolution {resolution})")

    def _scene_roots(self, split: str | None) -> list[tuple[str, Path]]:
        """``(split label, folder holding the scenes)`` pairs to scan."""
        if split is not None and split not in SPLITS:
            raise ValueError(f"DIML split must be one of {SPLITS} or None, got {split!r}")
        wanted = [split] if split is not None else list(SPLITS)
        found = []
        for s in wanted:
            for folder in (self.root / s, self.root / "indoor" / s):
                if folder.is_dir():
                    found.append((s, self._resolution_folder(folder)))
                    break
        if found:
            return found
        if split is not None:
            raise DataError(f"{self.root}: no DIML split folder {split}/ (nor indoor/{split}/)")
        return [("", self._resolution_folder(self.root))]

    def _resolution_folder(self, folder: Path) -> Path:
        if (folder / self.resolution).is_dir():
            return folder / self.resolution
        if any(folder.glob("*/color")):
            return folder
        raise DataError(f"{folder}: no {self.resolution}/ folder and no <scene>/color/ folders")

    def _scan(self, folder: Path, split: str) -> list[DimlItem]:
        items = []
        for rgb in sorted(folder.glob("*/color/*_c.png")):
            scene_dir = rgb.parent.parent
            stem = rgb.name[: -len("_c.png")]
            depth = scene_dir / self.depth_folder / f"{stem}_{self.depth_folder}.png"
            name = "/".join(p for p in (split, scene_dir.name, stem) if p)
            items.append(DimlItem(name, rgb, depth, scene_dir.name, split))
        return items

    def load(self, item: DimlItem) -> dict[str, Any]:
        rgb, depth = load_rgbd(item.rgb, item.depth, self.depth_scale)
        meta = {"depth_scale": self.depth_scale, "scene": item.scene, "split": item.split,
                "resolution": self.resolution}
        return self.make(rgb, depth, item.name, meta=meta)
