"""``rtdepth export MODEL --format onnx --out FILE``: ONNX export, verified against PyTorch on real samples."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from .. import deploy  # noqa: F401  (importing it lets eval/predict open .onnx files and artifacts)
from .app import app

_console = Console(stderr=True)


def _load_torch_model(spec: str):
    """A model folder / run folder, or a registered model name (random weights, said so)."""
    from ..engine import load_any
    from ..models import create_model, list_models

    if not Path(spec).exists() and spec in list_models():
        _console.print(f"note: {spec!r} is a model name, not a folder: exporting it with random weights")
        return create_model(spec), None
    net = load_any(spec)
    if not hasattr(net, "save_pretrained"):
        raise ValueError(f"{spec}: export needs a PyTorch model folder or run folder, not a "
                         f"{type(net).__name__} artifact")
    return net, spec


@app.command("export")
def export_command(
    model: str = typer.Argument(..., help="model folder (save_pretrained), training run folder, or model name"),
    out: Path = typer.Option(..., "--out", help="output .onnx file"),
    fmt: str = typer.Option("onnx", "--format", help="export format (onnx)"),
    size: Optional[str] = typer.Option(None, "--size", help="static input size WxH (default: the model's native size)"),
    batch: int = typer.Option(1, "--batch", min=1, help="static batch size"),
    opset: Optional[int] = typer.Option(None, "--opset", help="ONNX opset (default: 17 legacy, exporter's for dynamo)"),
    exporter: str = typer.Option("auto", "--exporter", help="auto | legacy | dynamo"),
    verify: bool = typer.Option(True, "--verify/--no-verify", help="compare ONNX Runtime with PyTorch"),
    tol: float = typer.Option(1e-3, "--tol", help="max abs error allowed, as a fraction of the depth range"),
    data: Optional[str] = typer.Option(None, "--data", help="KIND:ROOT samples for verification (default: synthetic)"),
    samples: int = typer.Option(4, "--samples", min=1, help="number of verification samples"),
    sidecar: bool = typer.Option(True, "--sidecar/--no-sidecar", help="write FILE.json beside the .onnx"),
) -> None:
    """Export MODEL to ONNX (input 'image' raw RGB [B,3,H,W] in [0,1], output 'depth'); exit 1 if the
    verification error exceeds --tol."""
    from ..deploy.artifact import write_sidecar
    from ..deploy.export import EXPORTERS, ExportError, ExportInputError, check_opset, export_onnx
    from ..utils import parse_size
    from .console import check_finite_options, fail
    from .paths import check_output_file

    # every check that needs no model first: bad usage is said before the model loads
    if fmt != "onnx":
        fail(f"--format must be onnx, got {fmt!r}")
    if exporter not in EXPORTERS:
        fail(f"--exporter must be one of {', '.join(EXPORTERS)}, got {exporter!r}")
    check_finite_options(tol=tol)
    if tol <= 0:
        fail(f"--tol must be > 0, got {tol:g}")
    if out.suffix.lower() != ".onnx":
        fail(f"--out {out}: the output file must end in .onnx, e.g. {out.with_suffix('.onnx')}")
    check_output_file(out, "--out", "model.onnx")
    try:
        check_opset(opset, exporter)
        hw = parse_size(size) if size else None
    except ValueError as err:
        fail(f"--opset: {err}" if "opset" in str(err) else f"--size: {err}")
    try:
        net, source = _load_torch_model(model)
        report = export_onnx(net, out, size=hw, opset=opset, verify=verify, samples=data, tol=tol, batch=batch,
                             exporter=exporter, source_model=source, num_samples=samples)
    except ExportInputError as err:
        fail(f"--size {size}: {err}" if size else err)
    except ExportError as err:  # the export itself failed, or the graph disagrees with PyTorch beyond --tol
        fail(err, 1)
    except (FileNotFoundError, ValueError, KeyError, TypeError) as err:
        fail(err)
    if sidecar:
        write_sidecar(out, scheme="export", precision="fp32", source_model=source, model=net,
                      input_size=report.input_size,
                      extra={"exporter": report.exporter, "opset": report.opset, "batch": report.batch,
                             "verification": report.verification.to_dict() if report.verification else None})
    h, w = report.input_size
    line = (f"{report.model} -> {out} ({report.size_bytes / 2**20:.1f} MiB, {report.exporter} exporter, "
            f"opset {report.opset}, input {w}x{h}, batch {report.batch}, {report.seconds:.1f} s)")
    Console().print(line, soft_wrap=True, highlight=False, markup=False)
    v = report.verification
    if v is not None:
        Console().print(f"verified on {v.samples} samples ({v.source}): max abs {v.max_abs:.3g}, "
                        f"mean abs {v.mean_abs:.3g}, max rel {v.max_rel:.3g} of range {v.depth_range:.3g} "
                        f"<= tol {v.tol:g}: ok", soft_wrap=True, highlight=False, markup=False)
