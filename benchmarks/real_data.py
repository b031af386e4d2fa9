"""The real evaluation sets and the per-set metrics, shared by the ``real_*`` scripts (a helper module, not a
script): ``real_sets()`` opens every real RGB-D set beside the repository (``../shared``) that is present,
``set_metrics`` scores one model on one set (unscaled, median-scaled, constant baselines)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from common import DOCS, REPO, write_named

from rtdepth.data import load_dataset
from rtdepth.data.sample import make_sample
from rtdepth.engine.inference import infer_images
from rtdepth.metrics import MetricAccumulator

REAL = REPO.parent / "shared" / "data" / "real"
FIX = REPO.parent / "shared" / "fixtures" / "real"
#: the doc of the real-frame tables
DOC = DOCS / "REAL.md"
METRICS = ("abs_rel", "rmse", "d1")


#: the cameras of the two small real sets in the ``frames`` layout (their SOURCE.md files give them)
REAL_FRAMES: dict[str, dict[str, Any]] = {
    "nyu_like_5": {"intrinsics": [518.0, 519.0, 325.5, 253.5], "depth_scale": 1000.0},
    "icl_nuim_5": {"intrinsics": [481.2, -480.0, 319.5, 239.5], "depth_scale": 5000.0},
}


class FramesDataset(torch.utils.data.Dataset):
    """Named colour + uint16 depth file pairs with one pinhole K (the single-frame fixtures)."""

    def __init__(self, name: str, pairs: list[tuple[Path, Path]], K: tuple[float, float, float, float],
                 depth_scale: float, max_depth: float) -> None:
        self.name, self.pairs, self.K, self.scale, self.max_depth = name, pairs, K, depth_scale, max_depth

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, i: int) -> dict[str, Any]:
        import cv2

        rgb_path, depth_path = self.pairs[i]
        bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
        raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
        if bgr is None or raw is None or raw.dtype != np.uint16:
            raise ValueError(f"{rgb_path} / {depth_path}: cannot read a colour image and a uint16 depth")
        fx, fy, cx, cy = self.K
        K = np.array([[fx, 0, cx], [0, abs(fy), cy], [0, 0, 1]], dtype=np.float64)
        meta = {"dataset": self.name, "name": f"{self.name}/{rgb_path.stem}", "min_depth": 1e-3,
                "max_depth": self.max_depth}
        return make_sample(bgr[..., ::-1].copy(), raw.astype(np.float32) / self.scale, meta, K=K)


#: the RealSense office sweep (validation only: no licence, never a test table): intrinsics were not recorded, so
#: a D435's typical colour camera at 640×480 is assumed (its SOURCE.md); depth in mm, far sensor noise masked
REALSENSE_VAL = {"root": REAL / "realsense_office_val", "K": (615.0, 615.0, 320.0, 240.0), "depth_scale": 1000.0,
                 "max_depth": 10.0}


def realsense_val(root: Path | None = None) -> FramesDataset:
    """The 65 pairs of ``realsense_office_val/associations.txt`` (``t rgb/NAME t depths/NAME`` lines) with the
    assumed camera :data:`REALSENSE_VAL`: for selecting models only (it is never a test set here)."""
    root = Path(REALSENSE_VAL["root"] if root is None else root)
    lines = (root / "associations.txt").read_text().split("\n")
    pairs = []
    for number, line in enumerate(lines, 1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != 4:
            raise ValueError(f"{root / 'associations.txt'}:{number}: expected 't rgb t depth', got {line!r}")
        pairs.append((root / fields[1], root / fields[3]))
    return FramesDataset("realsense_office_val", pairs, REALSENSE_VAL["K"], REALSENSE_VAL["depth_scale"],
                         REALSENSE_VAL["max_depth"])


def real_sets() -> dict[str, tuple[str, Any]]:
    """name → (scene kind, dataset); sets whose files are absent are left out (and reported)."""
    sets: dict[str, tuple[str, Any]] = {}

    def add(name: str, kind: str, make: Any) -> None:
        try:
            sets[name] = (kind, make())
        except (FileNotFoundError, OSError, ValueError) as err:
            print(f"skip {name}: {err}", file=sys.stderr)

    add("7scenes_val", "indoor", lambda: load_dataset("7scenes", str(REAL / "7scenes_400"), split=":320:400",
                                                       register=True))
    add("tum_fr3_cabinet", "indoor", lambda: load_dataset("tum", str(REAL / "tum_fr3_cabinet_keyframes")))
    add("tum_fr1_desk", "indoor", lambda: load_dataset("tum", str(FIX / "tum_fr1_desk"),
                                                        associations=str(FIX / "tum_fr1_desk" / "associations.txt")))
    add("nyu_like_5", "indoor", lambda: load_dataset("frames", str(REAL / "nyu_like_5"), **REAL_FRAMES["nyu_like_5"]))
    add("nyu_fixture", "indoor", lambda: FramesDataset(
        "nyu_fixture", [(FIX / "nyu" / "rgb_00000.jpg", FIX / "nyu" / "sync_depth_00000.png")],
        (518.8579, 519.4696, 325.5825, 253.7362), 1000.0, 10.0))
    add("icl_nuim_5", "indoor", lambda: load_dataset("frames", str(REAL / "icl_nuim_5"), **REAL_FRAMES["icl_nuim_5"]))
    add("kitti_fixture", "outdoor", lambda: FramesDataset(
        "kitti_fixture", [(FIX / "kitti" / "rgb_0000000005.png", FIX / "kitti" / "depth_0000000005.png")],
        (707.0493, 707.0493, 604.0814, 180.5066), 256.0, 80.0))
    for name, (_, ds) in list(sets.items()):
        if not (REAL.is_dir() or FIX.is_dir()) or len(ds) == 0:
            del sets[name]
    return sets


def pick(metrics: dict[str, Any]) -> dict[str, float]:
    return {k: round(float(metrics[k]), 4) for k in METRICS} | {"count": int(metrics["count"])}


def set_metrics(model: Any, ds: Any, median: float, train_focal: float | None, tta: str | None = None
                ) -> dict[str, Any]:
    """One inference pass over ``ds``; metrics without scaling, median-scaled, of the constant baseline and
    (``train_focal``: the training camera's focal length at the input) as if without the transform, which for
    a canonical-camera model is exactly ``pred · f_train / f`` (``d = d_c · f / f_c``). ``tta="flip"``:
    horizontal-flip test-time augmentation (``infer_images``)."""
    meta = ds[0]["meta"]
    rng = {"min_depth": float(meta.get("min_depth", 1e-3)) or 1e-3, "max_depth": float(meta.get("max_depth", 10.0))}
    accs = {"model": MetricAccumulator(**rng), "median_scaled": MetricAccumulator(align="median", **rng),
            "constant": MetricAccumulator(**rng), "oracle_constant": MetricAccumulator(align="median", **rng)}
    if train_focal is not None:
        accs["without_canonical"] = MetricAccumulator(**rng)
    W_in = model.input_size[1]
    for i in range(len(ds)):
        s = ds[i]
        fx = float(s["K"][0, 0]) if s.get("K") is not None else None
        pred = infer_images(model, [s["image"]], fx=[fx], tta=tta)[0][None]
        gt = s["depth"][None].float()
        name = str(s["meta"].get("name", i))
        accs["model"].update(pred, gt, name=name)
        accs["median_scaled"].update(pred, gt, name=name)
        accs["constant"].update(torch.full_like(gt, median), gt, name=name)
        accs["oracle_constant"].update(torch.full_like(gt, median), gt, name=name)  # = the frame's own median
        if train_focal is not None and fx is not None:
            f_in = fx * W_in / s["image"].shape[-1]
            accs["without_canonical"].update(pred * (train_focal / f_in), gt, name=name)
    return {k: pick({**a.compute(), "count": a.count}) for k, a in accs.items()}


def write_doc(name: str, text: str) -> None:
    """``text`` between the markers of section ``name`` of docs/REAL.md (atomically, :mod:`doc_sections`)."""
    write_named(DOC, name, text)
