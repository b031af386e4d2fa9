"""Data of the routing benchmark (docs/ROUTING.md): rendered indoor / outdoor scenes, degraded copies and
real RGB-D frames, each written in the ``folder`` layout under ``data/route/`` (ignored by git).

::

    OMP_NUM_THREADS=1 python benchmarks/route_data.py            # writes data/route/{train,test,expert}/...

Splits (renderer seeds are disjoint from every expert's training seeds, so no test scene was seen in training):

- ``train/{indoor,outdoor,degraded,real}``: the frames the router's policy is trained on.
- ``test/{indoor,outdoor,degraded,real}``: the mixed test set; ``real`` is 7-Scenes frames 300–399 (every 5th),
  plus TUM fr3/cabinet read in place by the ``tum`` reader (see ``route_benchmark.py``). The policy trains on
  7-Scenes frames 0–239 (every 4th), so real test frames are 60+ frames (2+ s) away from any training frame.
- ``expert/robust``: indoor + outdoor frames, 60 % of them degraded, for the robust expert
  (``configs/speed_050_robust.yaml``).

Degradations are this script's own (``rtdepth.perception.degrade`` is not on this branch): additive Gaussian
noise (σ 0.03–0.10), Gaussian blur (σ 1–2.5 px), and low light (gamma 1.8–2.8, gain 0.25–0.5, then sensor
noise σ 0.02), one per frame, drawn from a seeded generator. Real data are converted (never copied into the
repository): RGB re-encoded as PNG, depth re-encoded as uint16 mm (7-Scenes' 65535 = invalid → 0).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from rtdepth.data.io import read_depth_png, read_rgb, write_depth_png, write_rgb
from rtdepth.data.readers import load_dataset
from rtdepth.data.synthetic import render_dataset
from rtdepth.utils import write_bytes_atomic, write_json_atomic

REAL = Path("/work/shared/data/real")
SEVEN = REAL / "7scenes_400" / "data"
DEGRADATIONS = ("noise", "blur", "lowlight")

# (split, domain): (scene, seed, sequences, frames)
RENDERS = {
    ("train", "indoor"): ("indoor", 7100, 8, 10),
    ("train", "outdoor"): ("outdoor", 7200, 8, 10),
    ("test", "indoor"): ("indoor", 9100, 6, 8),
    ("test", "outdoor"): ("outdoor", 9200, 6, 8),
}
# degraded frames come from their own scenes
DEGRADED = {
    "train": [("indoor", 7300, 4, 10), ("outdoor", 7400, 4, 10)],
    "test": [("indoor", 9300, 4, 6), ("outdoor", 9400, 4, 6)],
}
ROBUST = [("indoor", 8100, 10, 16), ("outdoor", 8200, 10, 16)]


def degrade(rgb: np.ndarray, kind: str, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """One degradation of a uint8 RGB image; returns the image and its parameters."""
    x = rgb.astype(np.float32) / 255.0
    if kind == "noise":
        sigma = float(rng.uniform(0.03, 0.10))
        x = x + rng.normal(0.0, sigma, x.shape).astype(np.float32)
        params = {"sigma": sigma}
    elif kind == "blur":
        sigma = float(rng.uniform(1.0, 2.5))
        x = ndimage.gaussian_filter(x, sigma=(sigma, sigma, 0))
        params = {"sigma_px": sigma}
    elif kind == "lowlight":
        gamma, gain = float(rng.uniform(1.8, 2.8)), float(rng.uniform(0.25, 0.5))
        x = gain * np.power(x, gamma) + rng.normal(0.0, 0.02, x.shape).astype(np.float32)
        params = {"gamma": gamma, "gain": gain, "sigma": 0.02}
    else:
        raise ValueError(f"unknown degradation {kind!r}")
    return (np.clip(x, 0, 1) * 255 + 0.5).astype(np.uint8), {"kind": kind, **params}


def _info(name: str, min_depth: float, max_depth: float, depth_scale: float) -> dict:
    return {"name": name, "min_depth": min_depth, "max_depth": max_depth, "depth_scale": depth_scale,
            "classes": ["background"]}


def _write_frame(root: Path, name: str, rgb: np.ndarray, depth: np.ndarray, scale: float, meta: dict) -> None:
    write_rgb(root / "rgb" / f"{name}.png", rgb)
    write_depth_png(root / "depth" / f"{name}.png", depth, scale)
    write_json_atomic(root / "meta" / f"{name}.json", meta)


def _write_list(path: Path, names: list[str]) -> None:
    write_bytes_atomic(path, ("\n".join(names) + "\n").encode())


def _copy_degraded(src_roots: list[Path], out: Path, rng: np.random.Generator, p: float, name: str,
                   val_every: int = 0) -> None:
    """Frames of ``src_roots`` (all splits) into one folder at a common depth scale, each degraded with
    probability ``p``; ``val_every`` > 0 puts every k-th sequence into ``val.txt``."""
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "dataset.json", _info(name, 0.1, 80.0, 256.0))
    train, val = [], []
    for src in src_roots:
        info = json.loads((src / "dataset.json").read_text())
        ds = load_dataset("folder", str(src))
        for i, item in enumerate(ds.items):
            rgb = read_rgb(src / "rgb" / f"{item}.png")
            depth = read_depth_png(src / "depth" / f"{item}.png", info["depth_scale"])
            meta = json.loads((src / "meta" / f"{item}.json").read_text())
            if rng.uniform() < p:
                rgb, meta["degradation"] = degrade(rgb, DEGRADATIONS[int(rng.integers(3))], rng)
            meta["source"] = f"{src.name}/{item}"
            _write_frame(out, item, rgb, depth, 256.0, meta)
            seq = int(meta.get("sequence", 0))
            (val if val_every and seq % val_every == val_every - 1 else train).append(item)
    _write_list(out / "train.txt", train)
    if val:
        _write_list(out / "val.txt", val)


def seven_scenes(out: Path, frames: range) -> None:
    """7-Scenes frames (colour JPEG, depth uint16 mm, 65535 invalid) into the folder layout (depth mm)."""
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "dataset.json", _info("7scenes", 0.001, 10.0, 1000.0))
    K = np.loadtxt(SEVEN / "camera-intrinsics.txt")
    names = []
    for i in frames:
        stem = f"frame-{i:06d}"
        rgb = read_rgb(SEVEN / f"{stem}.color.jpg")
        raw = cv2.imread(str(SEVEN / f"{stem}.depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
        raw[raw >= 65535] = 0
        pose = np.loadtxt(SEVEN / f"{stem}.pose.txt")
        _write_frame(out, stem, rgb, raw / 1000.0, 1000.0,
                     {"K": K.tolist(), "pose": pose.tolist(), "sequence": 0, "frame": i})
        names.append(stem)
    _write_list(out / "test.txt", names)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("data/route"))
    ap.add_argument("--force", action="store_true", help="delete and rewrite the output folder")
    args = ap.parse_args()
    root: Path = args.out
    if args.force and root.exists():
        shutil.rmtree(root)
    size = (192, 256)
    raw = root / "_rendered"
    for (split, domain), (scene, seed, seqs, frames) in RENDERS.items():
        dst = root / split / domain
        if not (dst / "test.txt").is_file() and not (dst / "train.txt").is_file():
            render_dataset(dst, scene, seqs, frames, size, seed, split="test", progress=False)
    for split, renders in DEGRADED.items():
        dst = root / split / "degraded"
        if (dst / "train.txt").is_file():
            continue
        srcs = []
        for scene, seed, seqs, frames in renders:
            src = raw / f"{scene}_{seed}"
            if not (src / "test.txt").is_file():
                render_dataset(src, scene, seqs, frames, size, seed, split="test", progress=False)
            srcs.append(src)
        _copy_degraded(srcs, dst, np.random.default_rng(11 if split == "train" else 13), 1.0, f"degraded_{split}")
    dst = root / "expert" / "robust"
    if not (dst / "train.txt").is_file():
        srcs = []
        for scene, seed, seqs, frames in ROBUST:
            src = raw / f"{scene}_{seed}"
            if not (src / "test.txt").is_file():
                render_dataset(src, scene, seqs, frames, size, seed, split="test", progress=False)
            srcs.append(src)
        _copy_degraded(srcs, dst, np.random.default_rng(17), 0.6, "robust_train", val_every=5)
    if SEVEN.is_dir():
        if not (root / "train" / "real" / "test.txt").is_file():
            seven_scenes(root / "train" / "real", range(0, 240, 4))
        if not (root / "test" / "real" / "test.txt").is_file():
            seven_scenes(root / "test" / "real", range(300, 400, 5))
    else:
        print(f"{SEVEN}: not found; no real frames")
    print(f"wrote {root}")


if __name__ == "__main__":
    main()
