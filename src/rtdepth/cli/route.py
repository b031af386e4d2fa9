"""``rtdepth route train CONFIG`` / ``rtdepth route eval ROUTER --data DOMAIN=KIND:ROOT …``: the depth router.

Importing this module imports :mod:`rtdepth.route`, which registers router folders with ``load_any``: from then
on ``rtdepth predict``, ``eval`` (and every command that loads a model) accept a router folder.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from .. import route as _route  # noqa: F401  (registers the router folder loader)
from .app import app
from .console import EXIT_SOME_FAILED, err, fail, info, out

route_app = typer.Typer(help="Depth routing (MAV-SLAM §4.3): GRPO-trained PolicyNet over depth experts.",
                        no_args_is_help=True)
app.add_typer(route_app, name="route")


@route_app.command("train")
def route_train(
    config: Path = typer.Argument(..., help="route YAML config (see configs/route_*.yaml)"),
    overrides: Optional[List[str]] = typer.Argument(None, help="dotted overrides, e.g. grpo.epochs=50 out=runs/r"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in OUT from its checkpoint.pt"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Cache the experts' predictions once, train PolicyNet with GRPO, write OUT/model (a router folder)."""
    from ..config import ConfigError
    from ..route.config import load_route_config
    from ..route.train import train_router

    from .paths import check_output_folder

    try:
        cfg = load_route_config(config, overrides or [])
    except ConfigError as e:
        fail(e)
    check_output_folder(Path(cfg.out), "out=")
    try:
        summary = train_router(cfg, resume=resume, progress=progress, echo=info)
    except (FileNotFoundError, FileExistsError, ValueError, KeyError, ImportError) as e:
        fail(e)
    best = summary["best"]
    val = best.get("val_rmse")
    tail = f", val RMSE {val:.4f} at epoch {best['epoch']}" if isinstance(val, float) and not math.isnan(val) else ""
    info(f"{summary['train_frames']} frames, {len(summary['experts'])} experts{tail} -> {Path(cfg.out) / 'model'}")


def _parse_source(text: str, split: Optional[str]):
    from ..route.config import SourceConfig

    head, sep, rest = text.partition("=")
    domain, spec = (head, rest) if sep and ":" not in head and "/" not in head else ("", text)
    root = spec.split(":", 1)[1] if ":" in spec else spec
    return SourceConfig(data=spec, split=split or None, domain=domain or Path(root).name or root)


@route_app.command("eval")
def route_eval(
    router: str = typer.Argument(..., help="router folder, run folder, or shipped router name"),
    data: List[str] = typer.Option(..., "--data", help="[DOMAIN=]KIND:ROOT, repeatable (e.g. indoor=folder:data/x)"),
    split: Optional[str] = typer.Option(None, "--split", help="split of every source (default: all frames)"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="write the full result as JSON"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Each expert, routed (with and without the scale), the oracle and the mean of all experts, per domain."""
    from ..route import load_router
    from ..route.evaluate import compare
    from .paths import check_output_file, write_json_output

    check_output_file(json_path, "--json", "route_eval.json")
    try:
        sources = [_parse_source(d, split) for d in data]
        r = load_router(router)
        result = compare(r, sources, progress=progress)
    except (FileNotFoundError, ValueError, KeyError, ImportError) as e:
        fail(e)
    t = Table(title=f"router {router} on {result['frames']} frames ({', '.join(result['domains'])}), "
                    f"protocol none, {result['threads']} thread(s)")
    for col in ("method", "RMSE", "abs_rel", "δ1", "ms/frame"):
        t.add_column(col, justify="left" if col == "method" else "right")
    for m in result["methods"]:
        row = result["table"][m]
        ms = row["time_ms"]
        t.add_row(m, f"{row['all']['rmse']:.4f}", f"{row['all']['abs_rel']:.4f}", f"{row['all']['d1']:.4f}",
                  "needs GT" if ms is None else f"{ms:.2f}")
    out.print(t)
    c = Table(title="routing choices per domain (frames)")
    c.add_column("domain")
    for e in result["experts"]:
        c.add_column(e, justify="right")
    for d in result["domains"]:
        c.add_row(d, *[str(result["choices"][d].get(e, 0)) for e in result["experts"]])
    out.print(c)
    if json_path is not None:
        write_json_output(json_path, result)
        err.print(f"wrote {json_path}")
    if result["frames"] == 0:
        raise typer.Exit(EXIT_SOME_FAILED)
