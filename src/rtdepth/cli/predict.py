"""``rtdepth predict MODEL INPUT... --out DIR``: depth for images, folders and videos."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console

from .app import app

_console = Console(stderr=True)


@app.command("predict")
def predict_command(
    model: str = typer.Argument(..., help="model folder (save_pretrained) or training run folder"),
    inputs: List[Path] = typer.Argument(..., help="images, folders (searched recursively) and video files"),
    out: Path = typer.Option(..., "--out", help="output folder"),
    colormap: str = typer.Option("turbo", "--colormap", help="turbo | plasma | magma | gray"),
    save: str = typer.Option("color,png16", "--save", help="comma list of color, png16, npy, ply"),
    fx: Optional[float] = typer.Option(None, "--fx", help="focal length x, pixels of the input image"),
    fy: Optional[float] = typer.Option(None, "--fy", help="focal length y (default fx)"),
    cx: Optional[float] = typer.Option(None, "--cx", help="principal point x (default image centre)"),
    cy: Optional[float] = typer.Option(None, "--cy", help="principal point y (default image centre)"),
    fov: Optional[float] = typer.Option(None, "--fov", help="horizontal field of view in degrees (instead of fx)"),
    batch_size: int = typer.Option(4, "--batch-size", min=1),
    overwrite: bool = typer.Option(False, "--overwrite", help="recompute outputs that already exist"),
    ply_stride: int = typer.Option(1, "--ply-stride", min=1, help="keep every k-th pixel in point clouds"),
    backend: Optional[str] = typer.Option(None, "--backend", help="auto | torch | onnxruntime | openvino (auto: the "
                                                                  "fastest installed within 1 % of fp32, named)"),
    precision: Optional[str] = typer.Option(None, "--precision", help="fp32 | bf16 | fp16 | int8 (with --backend)"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Predict metric depth; writes NAME_color.png, NAME_depth.png (mm), NAME.npy, NAME.ply, predictions.json."""
    from ..deploy.auto import open_model
    from ..engine import make_camera, predict_paths

    try:
        camera = make_camera(fx, fy, cx, cy, fov)
        net, runtime_note = open_model(model, backend, precision)
        if runtime_note:
            _console.print(runtime_note, soft_wrap=True, markup=False, highlight=False)
        result = predict_paths(net, inputs, out, save=save, colormap=colormap, camera=camera,
                               batch_size=batch_size, overwrite=overwrite, ply_stride=ply_stride, progress=progress)
    except (FileNotFoundError, ValueError) as err:
        _console.print(f"[red]error:[/] {err}", soft_wrap=True, markup=True)
        raise typer.Exit(2) from None
    _console.print(f"{result['processed']} frame(s) written, {result['skipped']} already done, "
                   f"{result['failed']} failed -> {out}")
    if result["processed"] == 0 and result["skipped"] == 0:
        raise typer.Exit(1)
