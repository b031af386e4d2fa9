"""``rtdepth compress MODEL --scheme S --out DIR``: FP16, INT8, magnitude and structured pruning, combinations."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from .app import app

_console = Console(stderr=True)


def _mb(n: Optional[int]) -> str:
    return "—" if n is None else f"{n / 1e6:.2f} MB"


@app.command("compress")
def compress_command(
    model: str = typer.Argument(..., help="model folder (save_pretrained) or training run folder"),
    scheme: str = typer.Option(..., "--scheme", help="fp32 | fp16 | int8[:percentile|minmax|entropy] | "
                                                     "ov_int8[:mixed|performance] | ov_bf16 | prune:R | sprune:R, "
                                                     "joined by '+', e.g. prune:0.1+fp16"),
    out: Path = typer.Option(..., "--out", help="artifact folder to write"),
    calib: Optional[str] = typer.Option(None, "--calib", help="INT8 calibration data KIND:ROOT "
                                                              "(default: a rendered synthetic set)"),
    calib_split: Optional[str] = typer.Option(None, "--calib-split", help="split of --calib ('' or default: the "
                                                                          "whole dataset, as eval --split '')"),
    calib_samples: int = typer.Option(32, "--calib-samples", min=1, help="calibration images"),
    finetune_data: Optional[str] = typer.Option(None, "--finetune-data", help="fine-tune between pruning "
                                                                              "steps on KIND:ROOT"),
    finetune_split: Optional[str] = typer.Option(None, "--finetune-split", help="split of --finetune-data"),
    finetune_epochs: float = typer.Option(1.0, "--finetune-epochs", min=0.0, help="epochs of fine-tuning"),
    finetune_lr: float = typer.Option(1e-4, "--finetune-lr", help="Adam learning rate of fine-tuning"),
    finetune_batch: int = typer.Option(4, "--finetune-batch", min=1),
    finetune_loss: str = typer.Option("sig", "--finetune-loss", help="loss of fine-tuning (rtdepth.losses)"),
    eval_data: Optional[str] = typer.Option(None, "--eval", help="REL measured on KIND:ROOT (default: a freshly "
                                                                 "rendered synthetic test set)"),
    eval_split: Optional[str] = typer.Option(None, "--eval-split", help="split of --eval (default: all)"),
    fmt: Optional[str] = typer.Option(None, "--format", help="onnx (default) | openvino (default of ov_*) | torch"),
    prune_scope: str = typer.Option("layer", "--prune-scope", help="magnitude ranking per layer | global"),
    prune_steps: Optional[int] = typer.Option(None, "--prune-steps", min=1, help="gradual pruning steps"),
    exclude: str = typer.Option("head", "--int8-exclude", help="INT8 nodes kept float: head | none | "
                                                               "comma-separated node names"),
    activation_type: str = typer.Option("quint8", "--activation-type", help="INT8 activations: quint8 | qint8"),
    importance: str = typer.Option("balanced", "--importance", help="sprune importance: balanced | magnitude"),
    round_to: int = typer.Option(16, "--round-to", min=0, help="sprune keeps channel counts that are multiples "
                                                              "of this (0: prune exactly R)"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing artifact in --out"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="also write the report as JSON"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Compress MODEL by SCHEME into an artifact folder; prints REL before/after, size, parameters and MACs."""
    from ..deploy.compress import Finetune, SchemeError, compress, parse_scheme
    from .console import check_finite_options, fail
    from .paths import check_data_option, check_output_file, check_output_folder, write_json_output

    # every check that needs no model first (bad usage is said at once, exit 2)
    check_finite_options(finetune_epochs=finetune_epochs, finetune_lr=finetune_lr)
    if finetune_lr <= 0:
        fail(f"--finetune-lr must be > 0, got {finetune_lr:g}")
    try:
        parse_scheme(scheme)
    except (SchemeError, ValueError) as err:
        fail(err)
    check_output_folder(out, "--out", must_not_exist=not overwrite,
                        hint="pass --overwrite to replace its artifact, or choose another folder")
    check_output_file(json_path, "--json", "compress.json")
    check_data_option(calib, calib_split, "--calib")
    check_data_option(finetune_data, finetune_split, "--finetune-data")
    check_data_option(eval_data, eval_split, "--eval")
    finetune = None
    if finetune_data is not None:
        finetune = Finetune(data=finetune_data, epochs=finetune_epochs, lr=finetune_lr, batch_size=finetune_batch,
                            loss=finetune_loss, split=finetune_split)
    excl = exclude if exclude in ("head", "none") else [n.strip() for n in exclude.split(",") if n.strip()]
    try:
        report = compress(model, scheme, out, calib=calib, finetune=finetune, eval_data=eval_data, format=fmt,
                          calib_samples=calib_samples, calib_split=calib_split, eval_split=eval_split,
                          prune_scope=prune_scope, prune_steps=prune_steps, exclude=excl,
                          activation_type=activation_type, importance=importance, round_to=round_to or None,
                          overwrite=overwrite,
                          progress=progress)
    except (SchemeError, FileNotFoundError, FileExistsError, ValueError, KeyError, TypeError) as err:
        fail(err)
    table = Table(title=f"{Path(model).name} → {report.scheme} ({report.format}, {report.precision}); "
                        f"REL on {report.eval_data}")
    table.add_column("")
    table.add_column("before", justify="right")
    table.add_column("after", justify="right")
    table.add_row("REL (abs_rel)", f"{report.rel_before:.4f}", f"{report.rel_after:.4f} ({report.rel_change:+.1%})")
    table.add_row("d1", f"{report.metrics_before.get('d1', float('nan')):.4f}",
                  f"{report.metrics_after.get('d1', float('nan')):.4f}")
    table.add_row("deviation from source", "", f"{report.deviation:.2%}")
    table.add_row("size", _mb(report.size_before_bytes), _mb(report.size_bytes))
    if report.sparse_size_bytes is not None:
        table.add_row("size, sparse file", "", _mb(report.sparse_size_bytes))
    table.add_row("parameters", f"{report.params_before:,}", f"{report.params_after:,}")
    if report.sparsity is not None:
        table.add_row("non-zero parameters", "", f"{report.nonzero_params_after:,} (sparsity {report.sparsity:.3f})")
    table.add_row("GMACs", f"{report.macs_before / 1e9:.3f}", f"{report.macs_after / 1e9:.3f}")
    if report.calibration is not None:
        c = report.calibration
        table.add_row("calibration", "", f"{c['method']}, {c['samples']} images of {c['data']}")
    rt = report.steps.get("runtime", {})
    if rt:
        table.add_row("measured on", "", f"{rt.get('name')} ({rt.get('precision')})")
    Console().print(table)
    for note in rt.get("notes", []):
        _console.print(f"[yellow]note:[/] {note}", soft_wrap=True)
    _console.print(f"artifact → {out} ({report.seconds:.1f} s)")
    if json_path is not None:
        write_json_output(json_path, report.to_dict())
