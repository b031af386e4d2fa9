"""``rtdepth eval MODEL --data KIND:ROOT``: standard and structure-aware metrics under a named protocol."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Optional

import typer
from rich.table import Table

from . import options
from .app import app



def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4f}"
    return str(v)


def write_per_image_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """One row per image (``name`` first), columns the union of the metric keys, atomically."""
    from ..utils import atomic_path

    keys: list[str] = ["name"]
    for r in rows:
        keys += [k for k in r if k not in keys]
    with atomic_path(path) as tmp:
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, keys)
            w.writeheader()
            for r in rows:
                w.writerow({k: r.get(k, "") for k in keys})


@app.command("eval")
def eval_command(
    model: str = typer.Argument(..., help="model folder (save_pretrained) or training run folder"),
    data: str = typer.Option(..., "--data", help="KIND:ROOT, e.g. folder:data/synth or kitti:/data/kitti"),
    split: Optional[str] = typer.Option("test", "--split", help="dataset split ('' for the whole dataset)"),
    protocol: str = typer.Option("none", "--protocol", help="nyu | kitti_eigen | kitti_kb | none"),
    align: Optional[str] = typer.Option(None, "--align", help="median | lstsq | scale_shift (default: none)"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="write the result as JSON"),
    csv_path: Optional[Path] = typer.Option(None, "--csv", help="write per-image metrics as CSV"),
    structure: bool = typer.Option(True, "--structure/--no-structure", help="structure-aware metrics"),
    batch_size: int = typer.Option(4, "--batch-size", min=1),
    num_workers: int = typer.Option(0, "--num-workers", min=0, help="DataLoader worker processes"),
    min_depth: Optional[float] = typer.Option(None, "--min-depth", help="override the protocol's range"),
    max_depth: Optional[float] = typer.Option(None, "--max-depth"),
    backend: Optional[str] = options.BACKEND,
    precision: Optional[str] = options.PRECISION,
    tta: str = options.TTA,
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Evaluate MODEL on a dataset; prints a table that names the protocol and the alignment.

    A dataset without splits (one TUM sequence, a folder without split files) is evaluated whole, with a
    notice. Exits 2 on bad usage (unknown --data kind, protocol, missing model or data).
    """
    from ..data.readers import load_dataset, parse_data_spec, resolve_split
    from ..deploy.auto import open_model
    from ..engine import evaluate
    from ..engine.evaluate import ALIGNS, PROTOCOLS
    from .console import check_finite_options, fail, info, out, warn
    from .paths import check_output_file, write_json_output

    if protocol not in PROTOCOLS:
        fail(f"--protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    if align not in ALIGNS:
        fail(f"--align must be one of median, lstsq, scale_shift, got {align!r}")
    if tta not in ("none", "flip"):
        fail(f"--tta must be none or flip, got {tta!r}")
    check_finite_options(min_depth=min_depth, max_depth=max_depth)
    check_output_file(json_path, "--json", "metrics.json")
    check_output_file(csv_path, "--csv", "per_image.csv")
    try:
        kind, root = parse_data_spec(data)
        used_split, notice = resolve_split(kind, root, split)
        if notice:
            info(f"note: {notice}")
        net, runtime_note = open_model(model, backend, precision)
        if runtime_note:
            info(runtime_note)
        dataset = load_dataset(kind, root, split=used_split)
        result = evaluate(net, dataset, protocol=protocol, align=align, structure=structure, batch_size=batch_size,
                          min_depth=min_depth, max_depth=max_depth, per_image=csv_path is not None,
                          num_workers=num_workers, progress=progress, tta=tta)
    except (FileNotFoundError, ValueError, KeyError) as err:
        fail(err)
    per_image = result.pop("per_image", None)
    result = {"model": str(model), "data": data, "split": used_split, **result}
    title = (f"{Path(model).name} on {data} [{used_split or 'all'}]: protocol {protocol}, "
             f"align {align or 'none'}, {result['count']} images" + (f", tta {tta}" if tta != "none" else ""))
    out.print(title, soft_wrap=True, highlight=False, markup=False)
    table = Table()
    table.add_column("metric")
    table.add_column("value", justify="right")
    skip = {"model", "data", "split", "protocol", "align", "align_space", "count", "n_empty", "n_valid",
            "min_depth", "max_depth", "tta"}
    for k, v in result.items():
        if k not in skip and isinstance(v, (int, float)):
            table.add_row(k, _fmt(v))
    out.print(table)
    n_empty = int(result.get("n_empty", 0) or 0)
    if n_empty:
        warn(f"{n_empty} of {result['count']} images have no valid ground truth under protocol {protocol} "
             f"(depth range {result.get('min_depth')}–{result.get('max_depth')} m): left out of the means")
    if json_path is not None:
        write_json_output(json_path, result)
    if csv_path is not None and per_image is not None:
        try:
            write_per_image_csv(csv_path, per_image)
        except OSError as err:
            fail(f"--csv {csv_path}: cannot write ({(err.strerror or str(err)).lower()})")
