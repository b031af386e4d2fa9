"""``rtdepth bench MODEL_OR_ARTIFACT``: batch-1 latency (p50/p90/p99), fps, size, parameters, MACs, peak
memory — each thread count × PyTorch mode (or backend × precision) in a fresh subprocess."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from . import console
from .app import app


def _short(name: str) -> str:
    """``onnxruntime/CPUExecutionProvider`` → ``ort/CPU``; ``torch/jit`` and ``openvino/CPU`` unchanged."""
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


def _check_size(target: str, hw: tuple[int, int]) -> None:
    """``ValueError`` naming ``--size`` when the PyTorch model ``target`` cannot run at ``hw`` (its sides must be
    multiples of its ``input_multiple``)."""
    from ..engine import load_any
    from ..models import create_model
    from ..models.base import check_divisible

    net = load_any(target) if Path(target).exists() else create_model(target)
    multiple = int(getattr(net, "input_multiple", 1) or 1)
    if multiple > 1:
        try:
            check_divisible(getattr(net, "model_name", type(net).__name__), "--size", hw, multiple)
        except ValueError as err:
            raise ValueError(f"--size {hw[1]}x{hw[0]}: {err}") from None


@app.command("bench")
def bench_command(
    target: str = typer.Argument(..., help="model folder, .onnx file, OpenVINO .xml, artifact folder, or "
                                           "registered model name"),
    threads: str = typer.Option("1,2", "--threads", help="comma list of thread counts"),
    size: Optional[str] = typer.Option(None, "--size", help="input size WxH (PyTorch models; ONNX is static)"),
    runs: int = typer.Option(100, "--runs", min=1),
    warmup: int = typer.Option(10, "--warmup", min=0),
    backend: Optional[str] = typer.Option(None, "--backend", help="torch | onnxruntime | openvino, comma list "
                                                                  "(default: the artifact's own)"),
    precision: Optional[str] = typer.Option(None, "--precision", help="fp32 | bf16 | fp16 | int8, comma list "
                                                                      "(default: the artifact's)"),
    mode: str = typer.Option("eager", "--mode", help="PyTorch modes, comma list: eager, channels_last, jit, "
                                                      "compile, bf16, jit_bf16"),
    provider: Optional[str] = typer.Option(None, "--provider", help="device: cpu, cuda (torch); cpu, cuda, "
                                                                    "tensorrt (onnxruntime); CPU, GPU (openvino)"),
    json_path: Optional[Path] = typer.Option(None, "--json", help="write a JSON array of results "
                                                                    "(schema rtdepth.bench/1)"),
    in_process: bool = typer.Option(False, "--in-process", help="measure in this process (no fresh "
                                                                 "subprocess: peak memory is then not the model's)"),
) -> None:
    """Benchmark MODEL_OR_ARTIFACT at batch 1 and print one row per (backend, precision, mode, threads)."""
    from ..deploy.artifact import read_artifact
    from ..deploy.backends import default_backend, get_backend
    from ..deploy.backends.pytorch import TORCH_MODES
    from ..deploy.bench import BenchError, benchmark, benchmark_subprocess
    from ..models import list_models
    from ..models.assets import shipped_path
    from ..utils import parse_size
    from .paths import check_output_file, write_json_output

    check_output_file(json_path, "--json", "bench.json")
    try:
        thread_list = _int_list(threads, "--threads")
        modes = [m.strip() for m in mode.split(",") if m.strip()]
        bad = [m for m in modes if m not in TORCH_MODES]
        if bad or not modes:
            raise ValueError(f"--mode: unknown mode(s) {bad}; choose from {', '.join(TORCH_MODES)}")
        hw = parse_size(size) if size else None
        if not Path(target).exists() and shipped_path(target) is not None:  # a shipped model, by name
            target = str(shipped_path(target))
        if Path(target).exists():
            fmt = read_artifact(target).format  # resolved here once, so a bad file fails before any subprocess
        elif target in list_models():
            fmt = "torch"
        else:
            raise FileNotFoundError(f"{target}: neither a model/artifact path nor a registered model name")
        if hw is not None and fmt == "torch":  # the model's own size rule, before any subprocess loads and warms it
            _check_size(target, hw)
        backends = [b.strip() for b in backend.split(",") if b.strip()] if backend else [default_backend(fmt)]
        for b in backends:
            get_backend(b)  # unknown or not installed: say so now
        precisions: list[Optional[str]] = ([p.strip() for p in precision.split(",") if p.strip()]
                                           if precision else [None])
        if modes != ["eager"] and backends != ["torch"]:
            raise ValueError(f"--mode applies to the torch backend; {target} runs on {', '.join(backends)}")
    except (FileNotFoundError, ValueError, ImportError) as err:  # ArtifactError, RuntimeConfigError too
        console.fail(err, console.EXIT_USAGE)
    results = []
    for b in backends:
        for p in precisions:
            for m in modes:
                for t in thread_list:
                    what = f"torch/{m}" if b == "torch" else b
                    console.info(f"benchmarking {target}: {what}{' ' + p if p else ''}, {t} thread(s), {runs} runs "
                                 f"after {warmup} warm-up …")
                    kw = dict(threads=t, size=hw, runs=runs, warmup=warmup, mode=m, provider=provider, backend=b,
                              precision=p)
                    try:
                        r = benchmark(target, **kw) if in_process else benchmark_subprocess(target, **kw)
                    except (BenchError, ValueError, FileNotFoundError, ImportError) as err:
                        console.fail(err, console.EXIT_SOME_FAILED)
                    for note in r.notes:
                        console.warn(note)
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
    from rich.console import Console

    Console(width=max(console.out.width, 110)).print(table)
    if results and results[0].rss_source:
        console.info(f"RSS = peak resident memory ({results[0].rss_source}) of "
                     f"{'this process' if in_process else 'a fresh process per row'}")
    if json_path is not None:
        write_json_output(json_path, [r.to_dict() for r in results])
