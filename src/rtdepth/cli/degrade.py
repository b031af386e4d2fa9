"""``rtdepth degrade IN... --kind K --severity S --out DIR``: synthetic degradations of images."""

from __future__ import annotations

from pathlib import Path
from typing import List

import typer

from .app import app
from .console import EXIT_SOME_FAILED, fail, info, warn
from .paths import finish_batch


@app.command("degrade")
def degrade_command(
    inputs: List[Path] = typer.Argument(..., help="images or folders (searched recursively)"),
    kind: str = typer.Option(..., "--kind", help="a registered degradation kind (rtdepth.perception.kinds; an "
                             "unknown one is refused with the list)"),
    severity: int = typer.Option(3, "--severity", min=1, max=5, help="1 (slight) .. 5 (extreme)"),
    seed: int = typer.Option(0, "--seed", help="seed of the random parts (each image adds its index)"),
    out: Path = typer.Option(..., "--out", help="output folder: NAME.png + degradations.json"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Degrade images; haze uses the depth of a folder dataset (rtdepth synth layout), else a ground-plane prior."""
    from ..engine.progress import make_progress
    from ..perception import degrade, kind_names
    from ..perception.batch import BatchResult, collect_images, write_image
    from ..perception.degradations import degradation_params, to_uint8
    from .paths import check_output_folder

    if kind not in kind_names():
        fail(f"--kind must be one of {', '.join(kind_names())}, got {kind!r}")
    check_output_folder(out)
    items, skipped = collect_images(inputs)
    for s in skipped:
        warn(f"skipped {s}")
    if not items:
        fail("no images to degrade (every input is missing, a video or not an image)")
    index = {it.name: i for i, it in enumerate(items)}

    def one(item, rgb, depth):
        s = seed + index[item.name]
        y = degrade(rgb.astype("float32") / 255.0, kind, severity, s, depth=depth)
        dest = out / f"{item.name}.png"
        write_image(dest, to_uint8(y))
        return {"output": str(dest), "kind": kind, "severity": severity, "seed": s,
                "params": degradation_params(kind, severity, s, rgb.shape[:2], depth)}

    result = BatchResult(skipped=list(skipped))
    with make_progress(progress) as bar:
        task = bar.add_task(f"degrade {kind} s{severity}", total=len(items))
        finish_batch(items, one, result, bar, task, out / "degradations.json",
                     lambda: {"summary": result.summary(), "images": result.records, "errors": result.errors,
                              "skipped": result.skipped})
    for e in result.errors:
        warn(e)
    s = result.summary()
    info(f"{s['processed']} image(s) degraded ({kind}, severity {severity}) in {s['ms_median']} ms median, "
         f"{s['failed']} failed, {s['skipped']} skipped -> {out}")
    if result.failed or not result.processed:
        raise typer.Exit(EXIT_SOME_FAILED)
