"""``rtdepth restore IN... --out DIR [--method auto|classical|learned]``: assess, then restore each image."""

from __future__ import annotations

import time
from pathlib import Path
from typing import List

import typer

from .app import app
from .console import EXIT_SOME_FAILED, fail, info, warn
from .paths import finish_batch


@app.command("restore")
def restore_command(
    inputs: List[Path] = typer.Argument(..., help="images or folders (searched recursively)"),
    out: Path = typer.Option(..., "--out", help="output folder: NAME.png + restore.json"),
    method: str = typer.Option("auto", "--method", help="auto | classical | learned | none"),
    assessor: str = typer.Option("learned", "--assessor", help="learned | classical | vlm | model folder"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Restore images by their quality report; clean images are written unchanged."""
    from ..engine.progress import make_progress
    from ..perception import METHODS, assess, restore
    from ..perception.batch import BatchResult, write_image
    from .assess import open_batch
    from .paths import check_output_folder

    if method not in METHODS:
        fail(f"--method must be one of {', '.join(METHODS)}, got {method!r}")
    check_output_folder(out)
    fn, items, skipped = open_batch(assessor, inputs, "restore")
    passed = 0

    def one(item, rgb, depth):
        nonlocal passed
        report = assess(rgb, fn)
        t0 = time.perf_counter()
        y = restore(rgb, report, method=method)
        restore_ms = (time.perf_counter() - t0) * 1e3
        passed += int(report.clean)
        dest = out / f"{item.name}.png"
        write_image(dest, y)
        return {"output": str(dest), "report": report.to_dict(), "restored": not report.clean,
                "assess_ms": round(report.ms, 3), "restore_ms": round(restore_ms, 3)}

    result = BatchResult(skipped=list(skipped))
    with make_progress(progress) as bar:
        task = bar.add_task(f"restore ({method})", total=len(items))
        finish_batch(items, one, result, bar, task, out / "restore.json",
                     lambda: {"method": method, "assessor": assessor, "summary": result.summary(),
                              "images": result.records, "errors": result.errors, "skipped": result.skipped})
    for e in result.errors:
        warn(e)
    s = result.summary()
    info(f"{s['processed'] - passed} image(s) restored, {passed} clean passed through unchanged, "
         f"{s['ms_median']} ms median per image, {s['failed']} failed, {s['skipped']} skipped -> {out}")
    if result.failed or not result.processed:
        raise typer.Exit(EXIT_SOME_FAILED)
