"""``rtdepth synth``: render a synthetic RGB-D dataset in the folder layout."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer

from ..utils import parse_size
from .app import app
from .console import fail, out as stdout


@app.command()
def synth(
    out: Path = typer.Argument(..., help="Output folder (created; must be empty or hold the same dataset)."),
    scene: str = typer.Option("indoor", "--scene", help="indoor | outdoor"),
    sequences: int = typer.Option(1, "--sequences", "-s", help="Number of scenes (one camera sequence each)."),
    frames: int = typer.Option(8, "--frames", "-n", help="Frames per sequence."),
    size: str = typer.Option("256x192", "--size", help="Image size WIDTHxHEIGHT."),
    seed: int = typer.Option(0, "--seed", help="Seed; different seeds give disjoint scenes."),
    split: Optional[str] = typer.Option(
        None, "--split", help="Put every sample in this split file (train|val|test); default: split by sequence."
    ),
    resume: bool = typer.Option(False, "--resume", help="Skip frames already written (their meta JSON exists)."),
    world: str = typer.Option("basic", "--world", help="basic | rich (varied field of view, camera effects)."),
    rich_parts: Optional[str] = typer.Option(
        None, "--rich-parts", help="With --world rich: keep only these of its changes, comma-separated "
                                   "(fov,photos,blur,vignette,exposure,noise,tone,jpeg); default all."
    ),
    floor_views: bool = typer.Option(False, "--floor-views", help="Indoor: the same rooms with plain floors and the "
                                     "camera pitched 25-45 deg down."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Render S synthetic scenes of N frames each: RGB, exact z-depth, instances, intrinsics and poses."""
    from ..data.synthetic import render_dataset
    from .paths import check_output_folder

    check_output_folder(out, "OUT")
    try:
        hw = parse_size(size)
        t0 = time.perf_counter()
        root = render_dataset(out, scene=scene, sequences=sequences, frames=frames, size=hw, seed=seed,
                              split=split, progress=progress, resume=resume, world=world, rich_parts=rich_parts,
                              floor_views=floor_views)
        elapsed = time.perf_counter() - t0
    except (ValueError, FileExistsError) as e:
        fail(e)
    total = sequences * frames
    stdout.print(f"wrote {total} frames ({sequences} x {frames}, {scene}, {size}) to {root} "
                 f"in {elapsed:.1f} s = {total / max(elapsed, 1e-9):.1f} frames/s (rendering and writing)",
                    soft_wrap=True, highlight=False, markup=False)
