"""``rtdepth assess IN... [--assessor A] [--json F]``: a quality report per image and counts per category."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import List, Optional

import typer
from rich.table import Table

from .app import app
from .console import EXIT_SOME_FAILED, fail, info, out, warn


def open_batch(assessor: str, inputs: List[Path], verb: str):
    """The assessor and the images of an ``assess`` / ``restore`` run: a bad assessor name is one clear error,
    inputs that are not images are skipped with a warning, and no image at all ends the run."""
    from ..perception import load_assessor
    from ..perception.batch import collect_images

    try:
        fn = load_assessor(assessor)
    except (ValueError, FileNotFoundError) as e:
        fail(e)
    items, skipped = collect_images(inputs)
    for s in skipped:
        warn(f"skipped {s}")
    if not items:
        fail(f"no images to {verb} (every input is missing, a video or not an image)")
    return fn, items, skipped


@app.command("assess")
def assess_command(
    inputs: List[Path] = typer.Argument(..., help="images or folders (searched recursively)"),
    assessor: str = typer.Option("learned", "--assessor",
                                 help="learned | classical | vlm (RTDEPTH_VLM_BASE_URL, RTDEPTH_VLM_MODEL) | model folder"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="write every report and the counts here"),
    table: bool = typer.Option(True, "--table/--no-table", help="print one row per image"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Assess image quality: primary degradation, severity 0-5, score (1 = clean), per-image ms."""
    from ..engine.progress import make_progress
    from ..perception import assess, labels
    from ..perception.batch import BatchResult, run_batch
    from .paths import check_output_file, write_json_output

    check_output_file(json_path, "--json", "assess.json")
    fn, items, skipped = open_batch(assessor, inputs, "assess")

    def one(item, rgb, depth):
        return assess(rgb, fn).to_dict()

    result = BatchResult(skipped=list(skipped))
    with make_progress(progress) as bar:
        task = bar.add_task(f"assess ({assessor})", total=len(items))
        run_batch(items, one, result, bar, task)
    counts = Counter(r["primary"] for r in result.records)
    counts_all = {k: counts.get(k, 0) for k in labels()}
    if table and result.records:
        t = Table("image", "primary", "severity", "score", "ms", title=f"quality ({assessor})")
        for r in result.records:
            t.add_row(r["name"], r["primary"], str(r["severity"]), f"{r['score']:.3f}", f"{r['ms']:.2f}")
        out.print(t)
    t = Table("category", "frames", title="flagged frames")
    for k, v in counts_all.items():
        t.add_row(k, str(v))
    t.add_row("total", str(result.processed))
    out.print(t)
    if json_path is not None:
        write_json_output(json_path, {"assessor": assessor, "summary": result.summary(), "counts": counts_all,
                                      "reports": result.records, "errors": result.errors, "skipped": result.skipped})
    for e in result.errors:
        warn(e)
    s = result.summary()
    info(f"{s['processed']} image(s) assessed in {s['ms_median']} ms median, {s['failed']} failed, "
         f"{s['skipped']} skipped")
    if result.failed or not result.processed:
        raise typer.Exit(EXIT_SOME_FAILED)
