"""``rtdepth predict MODEL INPUT... --out DIR``: depth for images, folders and videos.

Exit status (``rtdepth.cli.console``): 0 when every input was predicted (or already done), 1 when some
inputs failed (each is listed with its reason, and in ``predictions.json``), 2 for bad usage (an unknown
option value, a model that cannot be loaded, an output folder that cannot be created).
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from . import options
from .app import app
from .console import EXIT_SOME_FAILED, fail, info, warn


@app.command("predict")
def predict_command(
    model: str = typer.Argument(..., help="model folder (save_pretrained) or training run folder"),
    inputs: List[Path] = typer.Argument(..., help="images, folders (searched recursively) and video files"),
    out: Path = typer.Option(..., "--out", help="output folder"),
    colormap: str = typer.Option("turbo", "--colormap", help="turbo | plasma | magma | gray"),
    save: str = typer.Option("color,png16", "--save", help="comma list of color, png16, npy, ply"),
    fx: Optional[float] = typer.Option(None, "--fx", help="focal length x, pixels of the input image"),
    fy: Optional[float] = options.FY,
    cx: Optional[float] = options.CX,
    cy: Optional[float] = options.CY,
    fov: Optional[float] = typer.Option(None, "--fov", help="horizontal field of view in degrees (instead of fx)"),
    batch_size: int = typer.Option(4, "--batch-size", min=1),
    overwrite: bool = typer.Option(False, "--overwrite", help="recompute outputs even when they are up to date"),
    ply_stride: int = typer.Option(1, "--ply-stride", min=1, help="keep every k-th pixel in point clouds"),
    backend: Optional[str] = options.BACKEND,
    precision: Optional[str] = options.PRECISION,
    tta: str = options.TTA,
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Predict metric depth; writes NAME_color.png, NAME_depth.png (mm), NAME.npy, NAME.ply, predictions.json.

    Frames already predicted by the same model from the same source with the same options are skipped;
    anything else is recomputed. Exits 1 when some inputs failed, 2 on bad usage.
    """
    from ..deploy.auto import open_model
    from ..engine.predict import OptionError, OutputPathError, make_camera, predict_paths, prepare_output_folder

    def flag(name: str) -> str:
        return "--" + name.replace("_", "-")

    try:
        camera = make_camera(fx, fy, cx, cy, fov)
        prepare_output_folder(out)  # fail before the model loads
        net, runtime_note = open_model(model, backend, precision)
        if runtime_note:
            info(runtime_note)
        result = predict_paths(net, inputs, out, save=save, colormap=colormap, camera=camera,
                               batch_size=batch_size, overwrite=overwrite, ply_stride=ply_stride, progress=progress,
                               tta=tta)
    except OptionError as err:
        fail(err.with_names(flag))
    except OutputPathError as err:
        fail(f"--out {err}")
    except (FileNotFoundError, ValueError) as err:
        fail(err)
    if result["ignored"]:
        shown = "; ".join(result["ignored"][:3]) + ("; …" if len(result["ignored"]) > 3 else "")
        n = len(result["ignored"])
        info(f"ignored {n} {'entry that is not an input' if n == 1 else 'entries that are not inputs'} ({shown})")
    recomputed = f" ({result['recomputed']} recomputed: source, model or options changed)" if result["recomputed"] \
        else ""
    info(f"{result['processed']} frame(s) written{recomputed}, {result['skipped']} already done, "
         f"{result['failed']} failed -> {out}")
    if result["failed"]:
        warn(f"{result['failed']} input(s) failed; reasons above and in {result['manifest']}")
        raise typer.Exit(EXIT_SOME_FAILED)
    if result["processed"] == 0 and result["skipped"] == 0:
        fail("no frame to predict", EXIT_SOME_FAILED)
