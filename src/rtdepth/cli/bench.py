"""``rtdepth bench MODEL_OR_ARTIFACT``: batch-1 latency (p50/p90/p99), fps, size, parameters, MACs, peak
memory — each thread count × PyTorch mode in a fresh subprocess."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .app import app

_console = Console(stderr=True)


def _short(name: str) -> str:
    """``onnxruntime/CPUExecutionProvider`` → ``ort/CPU``; ``torch/jit`` unchanged."""
    if name.startswith("onnxruntime/"):
        return "ort/" + name.split("/", 1)[1].replace("ExecutionProvider", "")
    return name


def _int_list(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{what} must be a comma list of integers, got {text!r}") from None
    if not values or min(values) < 1:
        raise ValueError(f"{what} must list integers >= 1, got {text!r}")
    return values


@app.command("bench")
def bench_command(
    target: str = typer.Argument(..., help="model folder, .onnx file, artifact folder, or registered model name"),
    threads: str = typer.Option("1,2", "--threads", help="comma list of thread counts"),
    size: Optional[str] = typer.Option(None, "--size", help="input size WxH (PyTorch models; ONNX is static)"),
    runs: int = typer.Option(100, "--runs", min=1),
    warmup: int = typer.Option(10, "--warmup", min=0),
    mode: str = typer.Option("eager", "--mode", help="PyTorch modes, comma list: eager, channels_last, jit, "
                                                      "compile, bf16, jit_bf16"),
    provider: Optional[str] = typer.Option(None, "--provider", help="ONNX Runtime provider: cpu, cuda, tensorrt"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="write a JSON array of results "
                                                                    "(schema rtdepth.bench/1)"),
    in_process: bool = typer.Option(False, "--in-process", help="measure in this process (no fresh "
                                                                 "subprocess: peak memory is then not the model's)"),
) -> None:
    """Benchmark MODEL_OR_ARTIFACT at batch 1 and print one row per (threads, mode)."""
    from ..deploy.artifact import read_artifact
    from ..deploy.bench import benchmark, benchmark_subprocess
    from ..deploy.runtime import TORCH_MODES
    from ..models import list_models
    from ..utils import parse_size, write_json_atomic

    try:
        thread_list = _int_list(threads, "--threads")
        modes = [m.strip() for m in mode.split(",") if m.strip()]
        bad = [m for m in modes if m not in TORCH_MODES]
        if bad or not modes:
            raise ValueError(f"--mode: unknown mode(s) {bad}; choose from {', '.join(TORCH_MODES)}")
        hw = parse_size(size) if size else None
        if Path(target).exists():
            if read_artifact(target).format == "onnx":
                if modes != ["eager"]:
                    raise ValueError(f"{target}: --mode applies to PyTorch models, this is an ONNX artifact")
        elif target not in list_models():
            raise FileNotFoundError(f"{target}: neither a model/artifact path nor a registered model name")
    except (FileNotFoundError, ValueError) as err:
        _console.print(f"[red]error:[/] {escape(str(err))}", soft_wrap=True)
        raise typer.Exit(2) from None
    results = []
    for m in modes:
        for t in thread_list:
            _console.print(f"benchmarking {target}: {m if not target.endswith('.onnx') else 'onnxruntime'}, "
                           f"{t} thread(s), {runs} runs after {warmup} warm-up …", highlight=False)
            try:
                if in_process:
                    r = benchmark(target, threads=t, size=hw, runs=runs, warmup=warmup, mode=m, provider=provider)
                else:
                    r = benchmark_subprocess(target, threads=t, size=hw, runs=runs, warmup=warmup, mode=m,
                                             provider=provider)
            except (RuntimeError, ValueError, FileNotFoundError) as err:
                _console.print(f"[red]error:[/] {escape(str(err))}", soft_wrap=True)
                raise typer.Exit(1) from None
            results.append(r)
    sizes = sorted({f"{r.input_size[1]}x{r.input_size[0]}" for r in results})
    table = Table(title=f"{target}: batch 1, input {', '.join(sizes)}", title_justify="left")
    for col in ("runtime", "prec", "thr", "p50 ms", "p90 ms", "p99 ms", "fps", "MiB", "Mparam", "GMAC",
                "GFLOP/s", "RSS MiB"):
        table.add_column(col, justify="left" if col in ("runtime", "prec") else "right", no_wrap=True)
    for r in results:
        table.add_row(_short(r.name), r.precision, str(r.threads), f"{r.p50_ms:.2f}", f"{r.p90_ms:.2f}",
                      f"{r.p99_ms:.2f}", f"{r.fps:.1f}",
                      "-" if r.size_bytes is None else f"{r.size_bytes / 2**20:.1f}",
                      "-" if r.params is None else f"{r.params / 1e6:.2f}",
                      "-" if r.macs is None else f"{r.macs / 1e9:.3f}",
                      "-" if r.gflops is None else f"{r.gflops:.1f}",
                      "-" if r.peak_rss_mb is None else f"{r.peak_rss_mb:.0f}")
    Console(width=max(Console().width, 110)).print(table)
    if results and results[0].rss_source:
        _console.print(f"RSS = peak resident memory ({results[0].rss_source}) of "
                       f"{'this process' if in_process else 'a fresh process per row'}", highlight=False)
    if json_path is not None:
        write_json_atomic(json_path, [r.to_dict() for r in results])
