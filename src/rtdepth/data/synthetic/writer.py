"""``render_dataset``: render synthetic sequences into the folder layout read by the ``folder`` reader.

::

    ROOT/dataset.json        name, min_depth, max_depth, depth_scale, classes, stuff, synthetic (the arguments)
    ROOT/train.txt val.txt test.txt
    ROOT/rgb/NAME.png        8-bit RGB
    ROOT/depth/NAME.png      uint16, metres = value / depth_scale, 0 = invalid
    ROOT/instances/NAME.png  uint16 instance ids, 0 = background
    ROOT/meta/NAME.json      K, pose (camera-to-world), instances (id → class), sequence, frame

Every file is written atomically; ``dataset.json`` first (it records the arguments), each frame's meta JSON
after its images, the split files last. Re-running with the same arguments re-renders identical files (or,
with ``resume=True``, skips frames whose meta file exists); a non-empty folder holding anything else is refused.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Sequence

from tqdm import tqdm

from ...utils import write_bytes_atomic, write_json_atomic
from ..io import write_depth_png, write_rgb, write_uint16_png
from .effects import WORLDS, check_rich_parts
from .scenes import CLASSES, DEPTH_RANGE, DEPTH_SCALE, SCENES, STUFF
from .sequence import SequenceRenderer, check_int, check_size, sample_name

RENDERER_VERSION = 1
SPLITS = ("train", "val", "test")


def split_sequences(sequences: int, split: str | None = None) -> dict[str, list[int]]:
    """Sequence indices per split file. With ``split`` given, all go to that split. Otherwise, with at least
    3 sequences, the last ``max(1, round(0.1·S))`` go to test and the one before them to val, the rest to
    train; with fewer than 3, everything is train."""
    if split is not None:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS} or None, got {split!r}")
        return {split: list(range(sequences))}
    if sequences < 3:
        return {"train": list(range(sequences))}
    n_test = max(1, round(0.1 * sequences))
    return {
        "train": list(range(sequences - n_test - 1)),
        "val": [sequences - n_test - 1],
        "test": list(range(sequences - n_test, sequences)),
    }


def dataset_info(scene: str, sequences: int, frames: int, size: tuple[int, int], seed: int, split: str | None,
                 world: str = "basic", rich_parts: tuple[str, ...] | None = None, floor_views: bool = False) -> dict:
    """The ``dataset.json`` content for these arguments (``world`` is recorded when it is not ``basic``,
    ``rich_parts`` when only some of the rich world's changes are kept, ``floor_views`` when set)."""
    lo, hi = DEPTH_RANGE[scene]
    info = {
        "name": f"synthetic-{scene}",
        "min_depth": lo,
        "max_depth": hi,
        "depth_scale": DEPTH_SCALE[scene],
        "classes": list(CLASSES),
        "stuff": list(STUFF),
        "synthetic": {
            "renderer_version": RENDERER_VERSION,
            "scene": scene,
            "sequences": sequences,
            "frames": frames,
            "height": size[0],
            "width": size[1],
            "seed": seed,
            "split": split,
        },
    }
    if world != "basic":
        info["synthetic"]["world"] = world
    if world == "rich":  # rich folders rendered before the photo textures existed are a different dataset
        info["synthetic"]["photo_textures"] = rich_parts is None or "photos" in rich_parts
    if rich_parts is not None:
        info["synthetic"]["rich_parts"] = list(rich_parts)
    if floor_views:
        info["synthetic"]["floor_views"] = True
    return info


def _check_out(out: Path, info: dict) -> None:
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a folder")
    if not out.is_dir() or not any(out.iterdir()):
        return
    ds = out / "dataset.json"
    if not ds.is_file():
        raise FileExistsError(f"{out}: folder is not empty and holds no dataset.json; choose an empty or new folder")
    try:
        old = json.loads(ds.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise FileExistsError(f"{ds}: unreadable ({e}); choose an empty or new folder") from e
    prev = old.get("synthetic") if isinstance(old, dict) else None
    if prev != info["synthetic"]:
        if not isinstance(prev, dict):
            raise FileExistsError(f"{out}: holds a dataset not rendered by `rtdepth synth`; choose an empty or new folder")
        diff = ", ".join(f"{k}={prev.get(k)!r} (asked {v!r})" for k, v in info["synthetic"].items() if prev.get(k) != v)
        raise FileExistsError(f"{out}: holds a different synthetic dataset ({diff}); choose an empty or new folder")


def render_dataset(
    out: str | os.PathLike,
    scene: str = "indoor",
    sequences: int = 1,
    frames: int = 8,
    size: tuple[int, int] = (192, 256),
    seed: int = 0,
    split: str | None = None,
    progress: bool = True,
    resume: bool = False,
    world: str = "basic",
    rich_parts: Sequence[str] | str | None = None,
    floor_views: bool = False,
) -> Path:
    """Render ``sequences`` scenes of ``frames`` frames each at ``size = (H, W)`` into ``out``; returns ``out``.

    Sample names are ``{scene}_s{seq:03d}_f{frame:04d}``; sequence ``s`` of seed ``k`` is the scene drawn from
    ``SeedSequence([k, s, scene])``, so datasets of different seeds hold disjoint scenes. ``world="rich"``
    adds per-sequence fields of view and per-frame camera effects (:mod:`.effects`; ``meta["effects"]``);
    ``rich_parts`` (a subset of ``RICH_PARTS``, e.g. ``("jpeg",)``) keeps only those of its changes, with every
    draw made as in the full rich world (the ablation of one change at a time). ``floor_views`` (indoor): the
    same rooms with plain floors and cameras pitched 25–45° down.
    """
    if scene not in SCENES:
        raise ValueError(f"scene must be one of {SCENES}, got {scene!r}")
    sequences = check_int("sequences", sequences, 1)
    frames = check_int("frames", frames, 1)
    seed = check_int("seed", seed, 0)
    size = check_size(size)
    splits = split_sequences(sequences, split)
    out = Path(out)
    if world not in WORLDS:
        raise ValueError(f"world must be one of {WORLDS}, got {world!r}")
    rich_parts = check_rich_parts(rich_parts)
    if rich_parts is not None and world != "rich":
        raise ValueError(f"rich_parts {list(rich_parts)} needs world='rich', got world={world!r}")
    if floor_views and scene != "indoor":
        raise ValueError(f"floor_views (pitched-down views over a plain floor) is an indoor option, got scene {scene!r}")
    info = dataset_info(scene, sequences, frames, size, seed, split, world, rich_parts, bool(floor_views))
    _check_out(out, info)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "dataset.json", info)
    scale = DEPTH_SCALE[scene]

    bar = tqdm(total=sequences * frames, desc=f"synth {scene}", unit="frame", disable=not progress)
    try:
        for s in range(sequences):
            seq = None
            for i in range(frames):
                name = sample_name(scene, s, i)
                meta_path = out / "meta" / f"{name}.json"
                if resume and meta_path.is_file():
                    bar.update(1)
                    continue
                if seq is None:
                    seq = SequenceRenderer(scene, frames, size, seed, s, world, rich_parts, bool(floor_views))
                f = seq.frame(i)
                write_rgb(out / "rgb" / f"{name}.png", f.rgb)
                write_depth_png(out / "depth" / f"{name}.png", f.depth, scale)
                write_uint16_png(out / "instances" / f"{name}.png", f.instances)
                meta = {
                    "K": f.K.tolist(),
                    "pose": f.pose.tolist(),
                    "instances": {str(k): v for k, v in sorted(f.instance_classes.items())},
                    "sequence": s,
                    "frame": i,
                    "scene": scene,
                }
                if f.effects is not None:
                    meta["effects"] = f.effects
                write_json_atomic(meta_path, meta)
                bar.update(1)
    finally:
        bar.close()
    for name, seqs in splits.items():
        lines = [sample_name(scene, s, i) for s in seqs for i in range(frames)]
        write_bytes_atomic(out / f"{name}.txt", ("\n".join(lines) + "\n").encode())
    return out
