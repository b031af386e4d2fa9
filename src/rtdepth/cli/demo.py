"""``rtdepth demo``: the main job on the embedded synthetic data (what ``make demo`` runs)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from .app import app
from .console import fail, out as stdout

METRICS = ("abs_rel", "sq_rel", "rmse", "silog", "d1", "d2", "fg_d1", "grad_mae")


@app.command()
def demo(
    out: Path = typer.Option(Path("demo_out"), "--out", help="output folder"),
    model: Optional[Path] = typer.Option(None, help="model folder (default: the shipped SPEED model)"),
    scene: str = typer.Option("indoor", help="indoor | outdoor"),
    sequences: int = typer.Option(2, min=1),
    frames: int = typer.Option(4, min=1),
    size: str = typer.Option("256x192", help="WIDTHxHEIGHT of the rendered test images"),
    seed: int = typer.Option(90_000, help="renderer seed (training data use seeds below 1000)"),
) -> None:
    """Render a fresh synthetic test set, predict with the shipped model, evaluate, and draw pictures."""
    from ..engine.demo import run_demo
    from ..utils import parse_size
    from .paths import check_output_folder

    check_output_folder(out)
    try:
        res = run_demo(out, model=model, scene=scene, sequences=sequences, frames=frames, size=parse_size(size),
                       seed=seed)
    except (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError) as e:
        fail(e)
    table = Table(title=f"{res['samples']} synthetic {scene} test images (seed {seed}), protocol none, "
                        f"per-image mean")
    table.add_column("predictor")
    for m in METRICS:
        table.add_column(m, justify="right")
    rows = [("baseline", res["baseline"]["metrics"])]
    if res["model"] is not None:
        rows.append((res["model"]["name"], res["model"]["metrics"]))
    for label, m in rows:
        table.add_row(label, *(f"{m[k]:.3f}" for k in METRICS))
    stdout.print(table, width=110)
    stdout.print(f"baseline constant = {res['baseline']['name']} ({res['baseline']['value_source']})")
    if res["model"] is None:
        stdout.print("[yellow]no shipped model in this checkout: only the baseline was evaluated[/]")
    else:
        stdout.print(f"pictures (RGB | ground truth | prediction | error): {res['pictures']}")
    stdout.print(f"metrics: {out / 'metrics.json'}")
