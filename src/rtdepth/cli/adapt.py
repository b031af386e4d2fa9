"""``rtdepth adapt RECORDING --out MODEL``: fine-tune a depth model to the camera of an RGB-D recording."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from . import options
from .app import app
from .console import EXIT_USAGE, fail, info


@app.command("adapt")
def adapt_command(
    recording: Path = typer.Argument(..., help="an RGB-D recording: TUM, 7-Scenes, frames (color/ + depth/) or "
                                               "folder layout"),
    out: Path = typer.Option(..., "--out", help="the model folder to write (the run goes to OUT.run/)"),
    kind: Optional[str] = typer.Option(None, "--kind", help="reader: tum | 7scenes | frames | folder (default: "
                                                            "detected from the layout)"),
    fx: Optional[float] = typer.Option(None, "--fx", help="focal length x, pixels of the recording's frames "
                                                          "(required when the reader has no intrinsics)"),
    fy: Optional[float] = options.FY,
    cx: Optional[float] = options.CX,
    cy: Optional[float] = options.CY,
    depth_scale: Optional[float] = typer.Option(None, "--depth-scale", help="depth PNG units per metre (frames: "
                                                                            "default 1000, tum: 5000)"),
    minutes: float = typer.Option(10.0, "--minutes", help="wall-clock budget of the whole command (the training gets what the evaluations leave)"),
    start: Optional[str] = typer.Option(None, "--start", help="start model (shipped name or folder): skip the "
                                                              "probe"),
    held_out: float = typer.Option(0.25, "--held-out", help="fraction of the recording, its last part in time, "
                                                            "held out for the report"),
    gap: int = typer.Option(5, "--gap", help="frames dropped between training and held-out frames"),
    max_steps: Optional[int] = typer.Option(None, "--max-steps", min=1, help="train this many steps instead of "
                                                                             "fitting --minutes"),
    resume: bool = typer.Option(False, "--resume", help="continue the interrupted run of --out"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="show progress bars"),
) -> None:
    """Adapt a model to a camera: probe the start models, calibrate the scale to the recording's depth sensor,
    fine-tune within the time budget, and report before/after on the held-out last part of the recording."""
    from ..data.camera import make_camera
    from ..engine.adapt import AdaptError, adapt
    from ..utils import OptionError

    try:
        camera = make_camera(fx, fy, cx, cy) if fx is not None or any(v is not None for v in (fy, cx, cy)) else None
    except OptionError as err:
        fail(err.with_names(lambda name: f"--{name}"), EXIT_USAGE)
    try:
        result = adapt(recording, out, kind=kind, camera=camera, depth_scale=depth_scale, minutes=minutes,
                       start=start, held_out=held_out, gap=gap, resume=resume, progress=progress,
                       max_steps=max_steps, log=info)
    except AdaptError as err:
        fail(err, EXIT_USAGE)
    except KeyboardInterrupt:
        raise typer.Exit(130) from None
    except (FileNotFoundError, FileExistsError, ValueError, OSError) as err:
        fail(err, 1)
    if result is None:
        raise typer.Exit(1)
    m, before = result.after, result.plan.before
    info(f"held-out abs_rel: start {before['start']['abs_rel']:.3f}, calibrated {before['calibrated']['abs_rel']:.3f}, "
         f"adapted {m['abs_rel']:.3f} (flat {before['flat']['abs_rel']:.3f}); median ratio {m['median_ratio']:.3f}; "
         f"{result.seconds:.0f} s -> {result.out} (report: {result.out / 'report.md'})")
