"""The generic folder layout (what ``rtdepth synth`` writes)::

    ROOT/dataset.json          {"name", "min_depth", "max_depth", "depth_scale", "classes": [...]}
    ROOT/train.txt val.txt test.txt   sample names, one a line (optional)
    ROOT/rgb/NAME.png          8-bit RGB (.jpg / .jpeg accepted)
    ROOT/depth/NAME.png        uint16, metres = value / depth_scale, 0 = invalid
    ROOT/instances/NAME.png    uint16 instance ids, 0 = background (optional)
    ROOT/meta/NAME.json        {"K": 3x3, "pose": 4x4 camera-to-world, "instances": {"id": "class"},
                                "sequence", "frame"} (optional)

``split=None`` reads the union of the split files present, or, without split files, every ``rgb/NAME.*``
that has a ``depth/NAME.png``. NAME may contain ``/`` (sub-folders).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..io import DataError
from .common import (
    PathLike,
    RGBDDataset,
    Transform,
    as_matrix,
    check_root,
    load_instances,
    load_rgbd,
    read_json,
    read_list_file,
    unique_in_order,
)

SPLITS = ("train", "val", "test")
RGB_EXTENSIONS = (".png", ".jpg", ".jpeg")


class FolderDataset(RGBDDataset):
    """Samples of the folder layout; see the module docstring. ``meta`` carries ``dataset`` (the name in
    dataset.json), ``name``, ``min_depth``, ``max_depth``, ``depth_scale``, ``classes`` and, when the sample
    has a meta file, ``sequence``, ``frame`` and ``instance_classes`` (``{instance id (int): class}``).
    Per-sample dicts differ in keys: batch with a collate that keeps ``meta`` as a list (the engine's)."""

    def __init__(self, root: PathLike, split: str | None = None, *, transform: Transform | None = None) -> None:
        self.root = check_root(root, "dataset folder")
        info = _read_dataset_json(self.root / "dataset.json")
        super().__init__(transform=transform, min_depth=info["min_depth"], max_depth=info["max_depth"],
                         depth_scale=info["depth_scale"])
        self.dataset_name = info["name"]
        self.classes: list[str] = info["classes"]
        self.split = split
        self.items = self._index(split)
        self._meta_cache: dict[str, dict[str, Any]] = {}

    # -- index ------------------------------------------------------------------------------------
    def _index(self, split: str | None) -> list[str]:
        if split is not None:
            path = self.root / f"{split}.txt"
            if not path.is_file():
                have = [s for s in SPLITS if (self.root / f"{s}.txt").is_file()]
                raise DataError(f"{path}: split file for split {split!r} not found (split files here: {have})")
            return self._names_in(path)
        files = [self.root / f"{s}.txt" for s in SPLITS if (self.root / f"{s}.txt").is_file()]
        if files:
            return unique_in_order(n for f in files for n in self._names_in(f))
        return self._discover()

    def _names_in(self, path: Path) -> list[str]:
        names = []
        for _, fields in read_list_file(path, min_fields=1, max_fields=1, what="split file"):
            name = fields[0]
            if Path(name).suffix.lower() in RGB_EXTENSIONS:
                name = name[: -len(Path(name).suffix)]
            names.append(name)
        return names

    def _discover(self) -> list[str]:
        rgb_dir = self.root / "rgb"
        if not rgb_dir.is_dir():
            raise DataError(f"{rgb_dir}: folder of RGB images not found")
        names = []
        for path in sorted(rgb_dir.rglob("*")):
            if path.suffix.lower() in RGB_EXTENSIONS and path.is_file():
                name = path.relative_to(rgb_dir).with_suffix("").as_posix()
                if (self.root / "depth" / f"{name}.png").is_file():
                    names.append(name)
        return unique_in_order(names)

    # -- files ------------------------------------------------------------------------------------
    def rgb_path(self, name: str) -> Path:
        """``rgb/NAME.png`` (or .jpg / .jpeg), the first that exists."""
        for ext in RGB_EXTENSIONS:
            path = self.root / "rgb" / f"{name}{ext}"
            if path.is_file():
                return path
        raise DataError(f"{self.root / 'rgb' / name}.png: RGB image of sample {name!r} not found (.png/.jpg/.jpeg)")

    def sample_meta(self, name: str) -> dict[str, Any]:
        """The parsed ``meta/NAME.json`` (``{}`` when absent): K, pose as arrays, instances as ``{int: str}``."""
        if name not in self._meta_cache:
            self._meta_cache[name] = _read_sample_meta(self.root / "meta" / f"{name}.json")
        return self._meta_cache[name]

    def load(self, item: str) -> dict[str, Any]:
        name = item
        rgb_path = self.rgb_path(name)
        rgb, depth = load_rgbd(rgb_path, self.root / "depth" / f"{name}.png", self.depth_scale)
        inst_path = self.root / "instances" / f"{name}.png"
        instances = load_instances(inst_path, rgb, rgb_path) if inst_path.is_file() else None
        info = self.sample_meta(name)
        meta: dict[str, Any] = {"depth_scale": self.depth_scale, "classes": list(self.classes)}
        for key in ("sequence", "frame"):
            if key in info:
                meta[key] = info[key]
        if "instances" in info:
            meta["instance_classes"] = dict(info["instances"])
        return self.make(rgb, depth, name, meta=meta, instances=instances, K=info.get("K"), pose=info.get("pose"))

    def sequence_key(self, index: int) -> tuple[str, int] | None:
        info = self.sample_meta(self.items[index])
        if "sequence" not in info:
            return None
        return info["sequence"], info.get("frame", index)


def _read_dataset_json(path: Path) -> dict[str, Any]:
    data = read_json(path, "dataset.json")
    if not isinstance(data, dict):
        raise DataError(f"{path}: must hold a JSON object, got {type(data).__name__}")
    for key in ("depth_scale", "min_depth", "max_depth"):
        if key not in data:
            raise DataError(f"{path}: field {key!r} missing")
        if not isinstance(data[key], (int, float)) or isinstance(data[key], bool):
            raise DataError(f"{path}: field {key!r} must be a number, got {data[key]!r}")
    if not data["depth_scale"] > 0:
        raise DataError(f"{path}: field 'depth_scale' must be > 0, got {data['depth_scale']}")
    if not 0 <= data["min_depth"] < data["max_depth"]:
        raise DataError(f"{path}: need 0 <= min_depth < max_depth, got {data['min_depth']}, {data['max_depth']}")
    classes = data.get("classes", [])
    if not isinstance(classes, list) or not all(isinstance(c, str) for c in classes):
        raise DataError(f"{path}: field 'classes' must be a list of strings")
    return {
        "name": str(data.get("name", path.parent.name)),
        "depth_scale": float(data["depth_scale"]),
        "min_depth": float(data["min_depth"]),
        "max_depth": float(data["max_depth"]),
        "classes": classes,
    }


def _read_sample_meta(path: Path) -> dict[str, Any]:
    if not path.is_file():
        return {}
    data = read_json(path, "sample meta file")
    if not isinstance(data, dict):
        raise DataError(f"{path}: must hold a JSON object, got {type(data).__name__}")
    out: dict[str, Any] = {}
    if data.get("K") is not None:
        out["K"] = as_matrix(data["K"], (3, 3), path, "K")
    if data.get("pose") is not None:
        pose = as_matrix(data["pose"], (4, 4), path, "pose")
        if not np.allclose(pose[3], [0, 0, 0, 1]):
            raise DataError(f"{path}: field 'pose' must have last row [0, 0, 0, 1], got {pose[3].tolist()}")
        out["pose"] = pose
    if data.get("instances") is not None:
        inst = data["instances"]
        if not isinstance(inst, dict):
            raise DataError(f"{path}: field 'instances' must map instance id to class name")
        try:
            out["instances"] = {int(k): str(v) for k, v in inst.items()}
        except ValueError:
            raise DataError(f"{path}: field 'instances' has a non-integer id in {list(inst)}") from None
    if data.get("sequence") is not None:
        out["sequence"] = str(data["sequence"])
    if data.get("frame") is not None:
        if not isinstance(data["frame"], int) or isinstance(data["frame"], bool):
            raise DataError(f"{path}: field 'frame' must be an integer, got {data['frame']!r}")
        out["frame"] = data["frame"]
    return out
