"""Prediction on images, folders (recursively) and videos, writing depth in several forms.

For every frame ``NAME`` (an image's path relative to its input folder without extension, or
``VIDEO_000123`` for frame 123 of ``VIDEO.mp4``) the requested outputs are written atomically into ``out``:

- ``color``: ``NAME_color.png``, colour-mapped depth (:func:`rtdepth.engine.colormap.colorize`);
- ``png16``: ``NAME_depth.png``, uint16 millimetres (``write_depth_png`` with scale 1000; saturates at 65.535 m);
- ``npy``:   ``NAME.npy``, float32 metres ``[H,W]``;
- ``ply``:   ``NAME.ply``, the coloured point cloud, through the given intrinsics or, when none are given,
  an assumed pinhole camera of 60° horizontal field of view (a warning says so).

A bad input (missing, undecodable) is reported and skipped; frames whose outputs all exist are skipped
unless ``overwrite`` (so an interrupted run resumes). ``predictions.json`` lists every frame, its files,
and the intrinsics used and whether they were given or assumed.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

import cv2
import numpy as np
import torch

from ..data.io import DataError, read_rgb, write_depth_png, write_rgb
from ..utils import atomic_path, write_json_atomic
from .colormap import COLORMAPS, colorize
from .inference import canonical_focal, infer_images
from .ply import depth_to_points, intrinsics_from_fov, write_ply
from .progress import console, make_progress

IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")
SAVE_CHOICES = ("color", "png16", "npy", "ply")
DEFAULT_FOV = 60.0
DEPTH_PNG_SCALE = 1000.0
MANIFEST = "predictions.json"


@dataclass(frozen=True)
class Source:
    kind: str  # "image" or "video"
    path: Path
    name: str  # output stem (may contain sub-folders for images found in a folder)


@dataclass(frozen=True)
class Camera:
    """Intrinsics in pixels of the input image; missing ``fy`` = ``fx``, missing centre = image centre.
    Without ``fx``, a horizontal field of view ``fov`` (degrees) defines them; ``assumed`` marks the default."""

    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    fov: float | None = None
    assumed: bool = False

    def K(self, width: int, height: int) -> np.ndarray:
        """The 3×3 intrinsics for an image of ``width × height`` pixels."""
        if self.fx is None:
            return intrinsics_from_fov(width, height, self.fov if self.fov is not None else DEFAULT_FOV)
        fy = self.fx if self.fy is None else self.fy
        cx = (width - 1) / 2.0 if self.cx is None else self.cx
        cy = (height - 1) / 2.0 if self.cy is None else self.cy
        return np.array([[self.fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def describe(self) -> dict[str, Any]:
        if self.fx is not None:
            return {"source": "given", "fx": self.fx, "fy": self.fy if self.fy is not None else self.fx,
                    "cx": self.cx if self.cx is not None else "image centre",
                    "cy": self.cy if self.cy is not None else "image centre"}
        return {"source": "assumed" if self.assumed else "given", "horizontal_fov_deg":
                self.fov if self.fov is not None else DEFAULT_FOV, "principal_point": "image centre"}


def make_camera(fx: float | None = None, fy: float | None = None, cx: float | None = None,
                cy: float | None = None, fov: float | None = None) -> Camera:
    """Validate intrinsics options: ``fx`` (with optional fy, cx, cy) or ``fov``, not both; none → assumed 60°."""
    if fx is None and any(v is not None for v in (fy, cx, cy)):
        raise ValueError("--fy/--cx/--cy need --fx (or give --fov alone)")
    if fx is not None and fov is not None:
        raise ValueError("give either --fx/--fy/--cx/--cy or --fov, not both")
    for label, v in (("fx", fx), ("fy", fy)):
        if v is not None and v <= 0:
            raise ValueError(f"--{label} must be positive, got {v}")
    if fov is not None and not 0 < fov < 180:
        raise ValueError(f"--fov must lie in (0, 180) degrees, got {fov}")
    if fx is None and fov is None:
        return Camera(fov=DEFAULT_FOV, assumed=True)
    return Camera(fx=fx, fy=fy, cx=cx, cy=cy, fov=fov)


def parse_save(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"png16,npy"`` → ``("png16", "npy")``; unknown names are an error listing the choices."""
    items = [s.strip() for s in (text.split(",") if isinstance(text, str) else text) if s.strip()]
    bad = [s for s in items if s not in SAVE_CHOICES]
    if bad or not items:
        raise ValueError(f"--save: unknown output(s) {bad}; choose from {','.join(SAVE_CHOICES)}")
    return tuple(dict.fromkeys(items))


def collect_sources(inputs: Sequence[str | os.PathLike]) -> tuple[list[Source], list[str]]:
    """Images, images found recursively in folders, and videos; returns ``(sources, errors)``."""
    sources: list[Source] = []
    errors: list[str] = []
    used: set[str] = set()

    def add(kind: str, path: Path, name: str) -> None:
        unique, k = name, 2
        while unique in used:
            unique, k = f"{name}_{k}", k + 1
        used.add(unique)
        sources.append(Source(kind, path, unique))

    for item in inputs:
        path = Path(item)
        if path.is_dir():
            found = sorted(p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_EXTS)
            if not found:
                errors.append(f"{path}: folder holds no images ({', '.join(IMAGE_EXTS)})")
            for p in found:
                add("image", p, p.relative_to(path).with_suffix("").as_posix())
        elif not path.is_file():
            errors.append(f"{path}: no such file or folder")
        elif path.suffix.lower() in VIDEO_EXTS:
            add("video", path, path.stem)
        elif path.suffix.lower() in IMAGE_EXTS:
            add("image", path, path.stem)
        else:
            errors.append(f"{path}: not an image ({', '.join(IMAGE_EXTS)}) or video ({', '.join(VIDEO_EXTS)})")
    return sources, errors


def output_paths(out: Path, name: str, save: Sequence[str]) -> dict[str, Path]:
    suffix = {"color": "_color.png", "png16": "_depth.png", "npy": ".npy", "ply": ".ply"}
    return {kind: out / f"{name}{suffix[kind]}" for kind in save}


def _frame_count(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    try:
        return max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0) if cap.isOpened() else 0
    finally:
        cap.release()


#: (source, frame name, frame index or None, uint8 RGB or None, error or None)
Frame = tuple[Source, str, int | None, np.ndarray | None, str | None]


def iter_frames(sources: Sequence[Source]) -> Iterator[Frame]:
    """Yield ``(source, name, frame_index, rgb uint8 [H,W,3] or None, error or None)`` for every frame."""
    for src in sources:
        if src.kind == "image":
            try:
                yield src, src.name, None, read_rgb(src.path), None
            except DataError as err:
                yield src, src.name, None, None, str(err)
            continue
        cap = cv2.VideoCapture(str(src.path))
        if not cap.isOpened():
            yield src, src.name, None, None, f"{src.path}: cannot open video"
            continue
        index = 0
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    break
                if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
                    yield (src, f"{src.name}_{index:06d}", index, None,
                           f"{src.path}: frame {index} is not a colour frame")
                else:
                    yield src, f"{src.name}_{index:06d}", index, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None
                index += 1
        finally:
            cap.release()
        if index == 0:
            yield src, src.name, None, None, f"{src.path}: no frame could be decoded"


def _save_npy(path: Path, depth: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        np.save(tmp, depth.astype(np.float32))


def predict_paths(
    model: Any,
    inputs: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    *,
    save: Sequence[str] = ("color", "png16"),
    colormap: str = "turbo",
    camera: Camera | None = None,
    batch_size: int = 4,
    overwrite: bool = False,
    ply_stride: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Predict depth for every frame of ``inputs`` and write ``save`` outputs into ``out``.

    Returns ``{"processed", "skipped", "failed", "errors", "manifest", "intrinsics"}`` (counts of frames).
    """
    save = parse_save(save)
    if colormap not in COLORMAPS:
        raise ValueError(f"--colormap must be one of {sorted(COLORMAPS)}, got {colormap!r}")
    if batch_size < 1:
        raise ValueError(f"--batch-size must be >= 1, got {batch_size}")
    camera = camera or make_camera()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if "ply" in save and camera.assumed:
        console.print(f"[yellow]warning:[/] no intrinsics given: point clouds assume a pinhole camera with a "
                      f"{DEFAULT_FOV:g}° horizontal field of view (pass --fx/--fy/--cx/--cy or --fov)")
    if camera.assumed and canonical_focal(model) is not None:
        console.print(f"[yellow]warning:[/] no intrinsics given: this model's metric scale depends on the focal "
                      f"length; assuming a {DEFAULT_FOV:g}° horizontal field of view (pass --fx or --fov)")
    sources, errors = collect_sources(inputs)
    for e in errors:
        console.print(f"[yellow]skipped:[/] {e}")
    manifest_path = out / MANIFEST
    entries: dict[str, dict[str, Any]] = {}
    if manifest_path.is_file() and not overwrite:
        try:
            entries = {e["name"]: e for e in json.loads(manifest_path.read_text()).get("frames", [])}
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError):
            entries = {}
    counts = {"processed": 0, "skipped": 0, "failed": len(errors)}
    saturated: list[str] = []

    def flush(pending: list[tuple[Source, str, int | None, np.ndarray, dict[str, Path]]]) -> None:
        if not pending:
            return
        images = [torch.from_numpy(rgb).permute(2, 0, 1).float().div_(255.0) for _, _, _, rgb, _ in pending]
        # a canonical-camera model maps its depth back with each frame's focal length (given or assumed)
        fx = [float(camera.K(img.shape[-1], img.shape[-2])[0, 0]) for img in images]
        depths = infer_images(model, images, fx=fx)
        for (src, name, frame, rgb, paths), d in zip(pending, depths):
            depth = d[0].numpy()
            try:
                for kind, path in paths.items():
                    path.parent.mkdir(parents=True, exist_ok=True)
                    if kind == "color":
                        write_rgb(path, colorize(depth, colormap))
                    elif kind == "png16":
                        write_depth_png(path, depth, DEPTH_PNG_SCALE)
                        if float(depth.max()) > 65535 / DEPTH_PNG_SCALE:
                            saturated.append(name)
                    elif kind == "npy":
                        _save_npy(path, depth)
                    else:
                        pts, cols = depth_to_points(depth, camera.K(depth.shape[1], depth.shape[0]), rgb, ply_stride)
                        write_ply(path, pts, cols)
            except (OSError, DataError, ValueError) as err:
                counts["failed"] += 1
                errors.append(f"{name}: cannot write outputs ({err})")
                console.print(f"[red]failed:[/] {name}: {err}")
                continue
            counts["processed"] += 1
            entries[name] = {"name": name, "source": str(src.path), "frame": frame,
                             "size": [int(depth.shape[1]), int(depth.shape[0])],
                             "depth_range_m": [float(depth.min()), float(depth.max())],
                             "files": {k: p.relative_to(out).as_posix() for k, p in paths.items()}}
        pending.clear()

    total = sum(1 if s.kind == "image" else max(_frame_count(s.path), 1) for s in sources)
    pending: list[tuple[Source, str, int | None, np.ndarray, dict[str, Path]]] = []
    with make_progress(progress) as bar:
        task = bar.add_task("predict", total=total)
        for src, name, frame, rgb, err in iter_frames(sources):
            if err is not None:
                counts["failed"] += 1
                errors.append(err)
                console.print(f"[yellow]skipped:[/] {err}")
                bar.advance(task)
                continue
            paths = output_paths(out, name, save)
            if not overwrite and all(p.is_file() for p in paths.values()):
                counts["skipped"] += 1
                bar.advance(task)
                continue
            pending.append((src, name, frame, rgb, paths))
            if len(pending) >= batch_size:
                flush(pending)
            bar.advance(task)
        flush(pending)
    if saturated:
        console.print(f"[yellow]warning:[/] {len(saturated)} depth PNG(s) saturated at 65.535 m "
                      f"(millimetre uint16); use --save npy for far depths")
    manifest = {
        "model": getattr(model, "model_name", type(model).__name__),
        "outputs": list(save), "colormap": colormap, "depth_png_scale": DEPTH_PNG_SCALE,
        "intrinsics": camera.describe() if "ply" in save else None,
        "counts": dict(counts), "errors": errors,
        "frames": sorted(entries.values(), key=lambda e: e["name"]),
    }
    write_json_atomic(manifest_path, manifest)
    return {**counts, "errors": errors, "manifest": str(manifest_path),
            "intrinsics": manifest["intrinsics"]}
