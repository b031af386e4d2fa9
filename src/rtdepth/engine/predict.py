"""Prediction on images, folders (recursively) and videos, writing depth in several forms.

For every frame ``NAME`` (an image's path relative to its input folder without extension, or
``VIDEO_000123`` for frame 123 of ``VIDEO.mp4``) the requested outputs are written atomically into ``out``:

- ``color``: ``NAME_color.png``, colour-mapped depth (:func:`rtdepth.engine.colormap.colorize`);
- ``png16``: ``NAME_depth.png``, uint16 millimetres (``write_depth_png`` with scale 1000; saturates at 65.535 m);
- ``npy``:   ``NAME.npy``, float32 metres ``[H,W]``;
- ``ply``:   ``NAME.ply``, the coloured point cloud, through the given intrinsics or, when none are given,
  an assumed pinhole camera of 60° horizontal field of view (a warning says so).

Inputs are found by :func:`rtdepth.engine.sources.scan_inputs`: a bad input (missing, undecodable, a broken
or looping link) is reported, counted as failed and skipped; other files in folders are listed as ignored.

Resuming (:mod:`rtdepth.engine.ledger`): a frame is skipped only when ``predictions.json`` (or the journal a
killed run left) records it with the same source file (path, size, mtime), the same model
(:func:`~rtdepth.engine.inference.model_identity`) and the same output options, and its files are intact;
``overwrite`` recomputes everything. A recomputed frame's entry replaces the old one and says why; files
of the old entry that the new one does not rewrite are removed, so no output disagrees with the index.

Decoding runs ahead of inference in a prefetch thread and writing behind it in a writer thread
(:mod:`rtdepth.engine.pipeline`), with bounded queues and in order.
"""

from __future__ import annotations

import errno
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import torch
from rich.markup import escape

from ..data.camera import DEFAULT_FOV, Camera, make_camera
from ..data.io import DataError, reset_conversion_notices, write_depth_png, write_rgb
from ..data.sample import image_tensor
from ..utils import OptionError, atomic_path
from .colormap import COLORMAPS, colorize
from ..models.predict import uses_focal
from .inference import TTA_MODES, check_tta, infer_images, model_identity
from .ledger import JOURNAL, MANIFEST, PredictionLedger
from .pipeline import AsyncWriter, prefetch
from .ply import depth_to_points, write_ply
from .progress import console, make_progress
from .sources import (IMAGE_EXTS, VIDEO_EXTS, Frame, FrameItem, Source, collect_sources, frame_count,
                      iter_frame_items, iter_frames, scan_inputs, source_key)

__all__ = ["Camera", "DEFAULT_FOV", "DEPTH_PNG_SCALE", "IMAGE_EXTS", "JOURNAL", "MANIFEST", "OptionError",
           "OutputPathError", "SAVE_CHOICES", "Source", "VIDEO_EXTS", "collect_sources", "iter_frames",
           "make_camera", "output_paths", "parse_save", "predict_paths", "Frame"]

SAVE_CHOICES = ("color", "png16", "npy", "ply")
DEPTH_PNG_SCALE = 1000.0
#: bumped when the outputs for the same model and options would change (invalidates earlier results)
OUTPUT_FORMAT = 1


class OutputPathError(ValueError):
    """The output folder cannot be used (it is a file, or lies under a file); the message names the path."""


def parse_save(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"png16,npy"`` → ``("png16", "npy")``; unknown names are an error listing the choices."""
    items = [s.strip() for s in (text.split(",") if isinstance(text, str) else text) if s.strip()]
    bad = [s for s in items if s not in SAVE_CHOICES]
    if bad or not items:
        raise OptionError("{save}: unknown output(s) %s; choose from %s", bad, ",".join(SAVE_CHOICES))
    return tuple(dict.fromkeys(items))


def output_paths(out: Path, name: str, save: Sequence[str]) -> dict[str, Path]:
    suffix = {"color": "_color.png", "png16": "_depth.png", "npy": ".npy", "ply": ".ply"}
    return {kind: out / f"{name}{suffix[kind]}" for kind in save}


def prepare_output_folder(out: str | os.PathLike) -> Path:
    """Create ``out`` (and its parents) or raise :class:`OutputPathError` naming what is in the way."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{out}: is an existing file, not a folder")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(f"{out}: cannot create a folder under {parent}, which is a file")
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(f"{out}: cannot create the output folder ({err.strerror})") from None
    if not os.access(out, os.W_OK):
        raise OutputPathError(f"{out}: the output folder is not writable")
    return out


def output_options(save: Sequence[str], colormap: str, camera: Camera, ply_stride: int,
                   camera_sets_depth: bool = False) -> dict[str, Any]:
    """The options that shape the written files (part of each frame's resume key): the camera when point clouds
    are written or when it sets the depth itself (``camera_sets_depth``: a canonical-camera model)."""
    opts: dict[str, Any] = {"format": OUTPUT_FORMAT, "save": sorted(save)}
    if "color" in save:
        opts["colormap"] = colormap
    if "png16" in save:
        opts["depth_png_scale"] = DEPTH_PNG_SCALE
    if "ply" in save or camera_sets_depth:
        opts["camera"] = camera.describe()
    if "ply" in save:
        opts["ply_stride"] = int(ply_stride)
    return opts


def _why(err: OSError) -> str:
    """An ``OSError``'s reason in words; NumPy's short write (no errno) on a full disk included."""
    if err.errno in (errno.ENOSPC, errno.EDQUOT) or "requested and" in str(err):
        return "no space left on device"
    return (err.strerror or str(err)).lower()


def _drop_unlisted(paths: dict[str, Path], previous: dict[str, Any] | None, out: Path) -> None:
    """Remove the files a frame's failed write already put in place, unless an earlier entry lists them:
    the folder then holds no file the manifest does not list."""
    listed = set((previous or {}).get("files", {}).values())
    for path in paths.values():
        if path.relative_to(out).as_posix() not in listed:
            path.unlink(missing_ok=True)


def _fold(ledger: PredictionLedger, header: dict[str, Any]) -> dict[str, Any]:
    """Fold the journal into the manifest; when even that cannot be written (the disk is full), the journal
    stays beside the old manifest and the next run reads both (nothing finished is lost)."""
    try:
        return ledger.fold(header)
    except OSError as err:
        try:
            ledger.close()
        except OSError:
            pass
        return {**header, "frames": None, "why": _why(err)}


def _save_npy(path: Path, depth: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        np.save(tmp, depth.astype(np.float32))


def _with_tensors(frames: Iterator[FrameItem]) -> Iterator[tuple[FrameItem, torch.Tensor | None]]:
    """Pair each decoded frame with its float ``[3,H,W]`` tensor in [0, 1] (the model's input)."""
    for f in frames:
        yield f, (None if f.rgb is None else image_tensor(f.rgb))


@dataclass
class _Written:
    """A frame handed to the writer: what to write and the entry to record."""

    item: FrameItem
    depth: np.ndarray
    paths: dict[str, Path]
    key: dict[str, Any]
    because: str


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
    overlap: bool = True,
    queue_depth: int | None = None,
    tta: str | None = None,
) -> dict[str, Any]:
    """Predict depth for every frame of ``inputs`` and write ``save`` outputs into ``out``.

    ``overlap`` decodes in a prefetch thread and writes in a writer thread (``queue_depth`` items each,
    default ``2 · batch_size``); ``overlap=False`` does everything in the calling thread. ``tta="flip"``:
    horizontal-flip test-time augmentation (:func:`~rtdepth.engine.inference.infer_images`; part of the key).
    Returns ``{"processed", "skipped", "failed", "recomputed", "errors", "ignored", "manifest",
    "intrinsics"}``: frame counts (``recomputed`` ⊆ ``processed``: frames whose earlier outputs were stale),
    the error and ignored-entry messages, the index path and the intrinsics used for point clouds.
    """
    save = parse_save(save)
    if colormap not in COLORMAPS:
        raise OptionError("{colormap} must be one of %s, got %r", sorted(COLORMAPS), colormap)
    if batch_size < 1:
        raise OptionError("{batch_size} must be >= 1, got %s", batch_size)
    if ply_stride < 1:
        raise OptionError("{ply_stride} must be >= 1, got %s", ply_stride)
    if tta not in TTA_MODES:
        raise OptionError("{tta} must be none or flip, got %r", tta)
    tta = check_tta(tta)
    depth_q = queue_depth if queue_depth is not None else 2 * batch_size
    if depth_q < 1:
        raise OptionError("{queue_depth} must be >= 1, got %s", depth_q)
    camera = camera or make_camera()
    out = prepare_output_folder(out)
    reset_conversion_notices()
    if "ply" in save and camera.assumed:
        console.print(f"[yellow]warning:[/] no intrinsics given: point clouds assume a pinhole camera with a "
                      f"{DEFAULT_FOV:g}° horizontal field of view")
    if not camera.assumed and not uses_focal(model):
        console.print("[yellow]note:[/] this is a fixed-camera model: the depth does not depend on the intrinsics "
                      "given (they shape the point clouds only); a canonical-camera model (canonical_focal) uses them")
    if camera.assumed and uses_focal(model):
        console.print(f"[yellow]warning:[/] no intrinsics given: this model's metric scale depends on the focal "
                      f"length; assuming a {DEFAULT_FOV:g}° horizontal field of view (pass --fx or --fov)")
    scan = scan_inputs(inputs, exclude=[out])
    errors = list(scan.errors)
    for e in errors:
        console.print(f"[yellow]skipped:[/] {escape(e)}", highlight=False, soft_wrap=True)
    model_id = model_identity(model)
    if model_id is None:
        console.print(f"[yellow]warning:[/] cannot identify the model ({type(model).__name__}): earlier outputs "
                      f"in {escape(str(out))} are not reused")
    options = output_options(save, colormap, camera, ply_stride, uses_focal(model))
    if tta is not None:  # only when set, so that the outputs of earlier runs without it stay reusable
        options["tta"] = tta
    total = sum(1 if s.kind == "image" else max(frame_count(s.path), 1) for s in scan.sources)
    ledger = PredictionLedger(out)
    for note in ledger.unreadable:
        console.print(f"[yellow]warning:[/] {escape(note)}", highlight=False, soft_wrap=True)
    counts = {"processed": 0, "skipped": 0, "failed": len(errors), "recomputed": 0}
    lock = threading.Lock()
    saturated: list[str] = []
    keys: dict[Path, dict[str, Any]] = {}

    def key_of(src: Source, index: int | None) -> dict[str, Any]:
        if src.path not in keys:
            try:
                keys[src.path] = source_key(src.path)
            except OSError:  # vanished since the scan: a key no later run matches
                return {"source": None, "frame": index, "model": model_id, "options": options}
        return {"source": keys[src.path], "frame": index, "model": model_id, "options": options}

    because: dict[str, str] = {}

    def is_done(src: Source, name: str, index: int | None) -> bool:
        if overwrite or model_id is None:
            because[name] = "overwrite" if overwrite else "model identity unknown"
            return False
        why = ledger.why_recompute(name, key_of(src, index))
        if why is None:
            return True
        because[name] = why
        return False

    def fail(message: str) -> None:
        with lock:
            counts["failed"] += 1
            errors.append(message)
        console.print(f"[red]failed:[/] {escape(message)}", highlight=False, soft_wrap=True)

    def write(job: _Written) -> None:
        item, depth = job.item, job.depth
        try:
            for kind, path in job.paths.items():
                path.parent.mkdir(parents=True, exist_ok=True)
                if kind == "color":
                    write_rgb(path, colorize(depth, colormap))
                elif kind == "png16":
                    write_depth_png(path, depth, DEPTH_PNG_SCALE)
                    if float(depth.max()) > 65535 / DEPTH_PNG_SCALE:
                        saturated.append(item.name)
                elif kind == "npy":
                    _save_npy(path, depth)
                else:
                    assert item.rgb is not None
                    pts, cols = depth_to_points(depth, camera.K(depth.shape[1], depth.shape[0]), item.rgb,
                                                ply_stride)
                    write_ply(path, pts, cols)
        except OSError as err:  # the destination, not this frame: stop here (see OutputPathError below)
            _drop_unlisted(job.paths, ledger.previous(item.name), out)
            raise OutputPathError(f"{out}: cannot write {item.name}'s outputs ({_why(err)}); stopped after "
                                  f"{counts['processed']} frame(s), all listed in {ledger.manifest_path.name}") \
                from None
        except (DataError, ValueError) as err:
            _drop_unlisted(job.paths, ledger.previous(item.name), out)
            fail(f"{item.name}: cannot write outputs ({err})")
            return
        files = {k: p.relative_to(out).as_posix() for k, p in job.paths.items()}
        old = ledger.previous(item.name)
        if old is not None:  # files of a replaced entry that this one does not rewrite are stale
            for rel in set((old.get("files") or {}).values()) - set(files.values()):
                (out / rel).unlink(missing_ok=True)
        try:
            ledger.record({
                "name": item.name, "source": str(item.source.path), "frame": item.index,
                "size": [int(depth.shape[1]), int(depth.shape[0])],
                "depth_range_m": [float(depth.min()), float(depth.max())],
                "files": files, "file_sizes": {rel: (out / rel).stat().st_size for rel in files.values()},
                "key": job.key, "computed_because": job.because,
            })
        except OSError as err:
            _drop_unlisted(job.paths, old, out)
            raise OutputPathError(f"{out}: cannot record {item.name} in the journal ({_why(err)}); stopped "
                                  f"after {counts['processed']} frame(s)") from None
        with lock:
            counts["processed"] += 1
            if job.because not in ("new", "overwrite"):
                counts["recomputed"] += 1

    def run_batch(pending: list[tuple[FrameItem, torch.Tensor]], submit: Callable[[_Written], None]) -> None:
        if not pending:
            return
        images = [image for _, image in pending]
        # the predict contract: a canonical-camera model maps its depth back with the camera's focal length
        depths = infer_images(model, images, cameras=camera, tta=tta)
        for (f, _), d in zip(pending, depths):
            submit(_Written(f, d[0].numpy(), output_paths(out, f.name, save), key_of(f.source, f.index),
                            because.get(f.name, "new")))
        pending.clear()

    frames = _with_tensors(iter_frame_items(scan.sources, is_done))  # runs in the prefetch thread
    writer: AsyncWriter[_Written] | None = AsyncWriter(write, depth=depth_q) if overlap else None
    submit = writer.submit if writer is not None else write
    pending: list[tuple[FrameItem, torch.Tensor]] = []
    try:
        with make_progress(progress) as bar:
            task = bar.add_task("predict", total=total)
            for item, image in (prefetch(frames, depth=depth_q) if overlap else frames):
                if item.error is not None:
                    with lock:
                        counts["failed"] += 1
                        errors.append(item.error)
                    console.print(f"[yellow]skipped:[/] {escape(item.error)}", highlight=False, soft_wrap=True)
                elif item.done:
                    with lock:
                        counts["skipped"] += 1
                else:
                    pending.append((item, image))
                    if len(pending) >= batch_size:
                        run_batch(pending, submit)
                bar.advance(task)
            run_batch(pending, submit)
            if writer is not None:
                writer.close()  # re-raises an unexpected error of the writer thread
    except BaseException:
        if writer is not None:  # keep what was computed: finish the queued writes, then report the error
            writer.__exit__(BaseException, None, None)
        raise
    finally:
        manifest = _fold(ledger, {
            "model": getattr(model, "model_name", None) or type(model).__name__,
            "model_identity": model_id,
            "outputs": list(save), "colormap": colormap, "depth_png_scale": DEPTH_PNG_SCALE,
            "intrinsics": camera.describe() if "ply" in save or uses_focal(model) else None,
            "model_camera": "canonical" if uses_focal(model) else "fixed",
            "counts": dict(counts), "errors": errors, "ignored": list(scan.ignored),
        })
    if manifest["frames"] is None:
        raise OutputPathError(f"{out}: cannot write {MANIFEST} ({manifest['why']}); the frames written are "
                              f"listed in {JOURNAL}, which the next run into this folder reads")
    if saturated:
        console.print(f"[yellow]warning:[/] {len(saturated)} depth PNG(s) saturated at 65.535 m "
                      f"(millimetre uint16); save npy for far depths")
    return {**counts, "errors": errors, "ignored": list(scan.ignored), "manifest": str(ledger.manifest_path),
            "intrinsics": manifest["intrinsics"]}
