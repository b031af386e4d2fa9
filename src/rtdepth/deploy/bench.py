"""The benchmark harness: batch-1 latency, throughput, size, parameters, MACs and peak memory of a model
or artifact, with the backend and thread count named.

:func:`benchmark` measures in this process; :func:`benchmark_subprocess` runs it in a fresh Python process
(``python -m rtdepth.deploy.bench``) — thread pools are process-global in PyTorch and the peak RSS of a fresh
process is the memory a deployment would need, so the command line runs every thread count that way.

Timing: ``warmup`` untimed calls, then ``runs`` calls of ``runtime.forward`` on one fixed input at the
benchmark size, each timed with ``time.perf_counter_ns`` (the ONNX path includes the tensor → NumPy copy).
Percentiles are NumPy's linear interpolation; ``fps = 1000 / p50_ms``; ``gflops = 2 · MACs / p50``.

MACs: PyTorch models are counted by :func:`rtdepth.models.profile.count_macs` (the ATen ops executed); ONNX
graphs by :func:`onnx_macs` from inferred shapes (Conv, ConvTranspose, MatMul, Gemm and their integer/QLinear
forms) — ONNX Runtime's symbolic shape inference where available (it evaluates the shape arithmetic the legacy
exporter leaves in front of ``Pad``), else ``onnx.shape_inference`` with data propagation.

Peak memory: the RSS high-water mark ``VmHWM`` from ``/proc/self/status`` (fallback
``getrusage(RUSAGE_SELF).ru_maxrss``), in MiB, read at the end of the run; ``baseline_rss_mb`` is ``VmRSS``
after the imports and before loading the model (Python + torch + onnxruntime themselves). Meaningful as the
deployment's peak only when ``fresh_process`` is true.

JSON schema (``BenchResult.to_dict()``, ``"schema": "rtdepth.bench/1"``)::

    schema, model (what was loaded), name (runtime: torch/jit, onnxruntime/CPUExecutionProvider),
    backend ("torch"|"onnxruntime"), mode (PyTorch mode or null), provider (ONNX Runtime provider or null),
    precision ("fp32"|"fp16"|"int8"|"bf16"), threads, input_size [H, W], batch (1), runs, warmup,
    p50_ms, p90_ms, p99_ms, mean_ms, min_ms, max_ms, std_ms, fps,
    cpu_p50_ms (median CPU time of this process per call, all threads: on a shared machine the time the
    work itself took, without waiting for a core),
    size_bytes (files loaded; null for an in-memory model), files [paths],
    params, params_source ("torch"|"onnx_graph"), macs, macs_source ("torch"|"onnx_graph"), gflops,
    peak_rss_mb, baseline_rss_mb, rss_source ("VmHWM"|"ru_maxrss"), fresh_process (bool),
    load_s (building the runtime, incl. tracing/compiling), host {cpu, cores, python, torch, onnxruntime},
    timestamp (ISO 8601, UTC)
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

SCHEMA = "rtdepth.bench/1"


@dataclass
class BenchResult:
    """One benchmark (see the module docstring for every field)."""

    model: str
    name: str
    backend: str
    mode: str | None
    provider: str | None
    precision: str
    threads: int
    input_size: tuple[int, int]
    runs: int
    warmup: int
    p50_ms: float
    p90_ms: float
    p99_ms: float
    mean_ms: float
    min_ms: float
    max_ms: float
    std_ms: float
    fps: float
    size_bytes: int | None
    files: list[str]
    params: int | None
    params_source: str | None
    macs: int | None
    macs_source: str | None
    gflops: float | None
    peak_rss_mb: float | None
    baseline_rss_mb: float | None
    rss_source: str | None
    fresh_process: bool
    load_s: float
    cpu_p50_ms: float | None = None
    batch: int = 1
    host: dict[str, Any] = field(default_factory=dict)
    timestamp: str = ""
    schema: str = SCHEMA

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["input_size"] = list(self.input_size)
        return {"schema": d.pop("schema"), **d}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "BenchResult":
        if d.get("schema") != SCHEMA:
            raise ValueError(f"not a {SCHEMA} result (schema={d.get('schema')!r})")
        names = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown BenchResult field(s) {unknown}")
        d = dict(d)
        d["input_size"] = tuple(d["input_size"])
        return cls(**d)


# --- statistics ---------------------------------------------------------------------------------------------
def latency_stats(times_ms: Any) -> dict[str, float]:
    """p50/p90/p99 (linear interpolation), mean, min, max, std (population) and fps = 1000 / p50 of
    per-call latencies in milliseconds."""
    t = np.asarray(times_ms, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"need a non-empty 1-D list of latencies, got shape {t.shape}")
    if not np.isfinite(t).all() or (t < 0).any():
        raise ValueError("latencies must be finite and non-negative")
    p50, p90, p99 = (float(v) for v in np.percentile(t, [50, 90, 99]))
    return {"p50_ms": p50, "p90_ms": p90, "p99_ms": p99, "mean_ms": float(t.mean()), "min_ms": float(t.min()),
            "max_ms": float(t.max()), "std_ms": float(t.std()), "fps": 1000.0 / p50 if p50 > 0 else math.inf}


def peak_rss_mb() -> tuple[float | None, str | None]:
    """The process's RSS high-water mark in MiB and where it came from (``VmHWM`` or ``ru_maxrss``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0, "VmHWM"
    except OSError:
        pass
    try:
        kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return (kb / 1024.0 if sys.platform != "darwin" else kb / 2**20), "ru_maxrss"
    except (OSError, ValueError):
        return None, None


def current_rss_mb() -> float | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def host_info() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import onnxruntime as ort

        ort_version = ort.__version__
    except ImportError:
        ort_version = None
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
            "onnxruntime": ort_version}


# --- MACs of an ONNX graph ----------------------------------------------------------------------------------
def _shape_table(graph: Any) -> dict[str, list[int | None]]:
    shapes: dict[str, list[int | None]] = {}
    for vi in list(graph.input) + list(graph.value_info) + list(graph.output):
        t = vi.type.tensor_type
        if t.HasField("shape"):
            shapes[vi.name] = [d.dim_value if d.HasField("dim_value") else None for d in t.shape.dim]
    for init in graph.initializer:
        shapes[init.name] = list(init.dims)
    return shapes


def _known(shape: list[int | None] | None) -> bool:
    return shape is not None and all(isinstance(d, int) and d > 0 for d in shape)


def onnx_macs(model: Any) -> int:
    """Multiply-accumulates of one run of an ONNX graph (a path or a ``ModelProto``), from inferred shapes
    (see the module docstring):

    * Conv (also ConvInteger, QLinearConv): ``N · C_out · ∏ out_spatial · (C_in / groups) · ∏ kernel``;
    * ConvTranspose: ``N · C_in · ∏ in_spatial · (C_out / groups) · ∏ kernel`` (as torch's flop counter);
    * MatMul (MatMulInteger, QLinearMatMul): ``∏ output · K``; Gemm: ``M · N · K``.

    Other ops (elementwise, pooling, resize) are not counted, as in ``count_macs``. Raises ``ValueError``
    naming the node whose shapes cannot be inferred (dynamic dimensions).
    """
    import onnx
    from onnx import shape_inference

    proto = onnx.load(str(model)) if isinstance(model, (str, os.PathLike)) else model
    try:  # evaluates shape arithmetic (Shape → Gather → Concat → Pad) that onnx's inference leaves open
        from onnxruntime.tools.symbolic_shape_infer import SymbolicShapeInference

        inferred = SymbolicShapeInference.infer_shapes(proto, auto_merge=True)
    except Exception:  # onnxruntime absent, or an op its symbolic pass does not know
        inferred = None
    if inferred is None:
        inferred = shape_inference.infer_shapes(proto, strict_mode=False, data_prop=True)
    graph = inferred.graph
    shapes = _shape_table(graph)
    total = 0
    # (x index, w index) per op type
    conv_like = {"Conv": (0, 1), "ConvInteger": (0, 1), "QLinearConv": (0, 3)}
    mm_like = {"MatMul": (0, 1), "MatMulInteger": (0, 1), "QLinearMatMul": (0, 3)}
    for node in graph.node:
        op = node.op_type
        if op not in conv_like and op not in mm_like and op not in ("ConvTranspose", "Gemm"):
            continue
        where = f"node {node.name or '?'} ({op})"
        if op in conv_like or op == "ConvTranspose":
            xi, wi = conv_like.get(op, (0, 1))
            x, w, y = shapes.get(node.input[xi]), shapes.get(node.input[wi]), shapes.get(node.output[0])
            if not (_known(x) and _known(w) and _known(y)):
                raise ValueError(f"{where}: shapes not inferable (input {x}, weight {w}, output {y})")
            k = int(np.prod(w[2:])) if len(w) > 2 else 1
            if op == "ConvTranspose":
                # weight [C_in, C_out / groups, k...]
                total += x[0] * w[0] * int(np.prod(x[2:])) * w[1] * k
            else:
                # weight [C_out, C_in / groups, k...]
                total += y[0] * w[0] * int(np.prod(y[2:])) * w[1] * k
        elif op in mm_like:
            ai, bi = mm_like[op]
            a, y = shapes.get(node.input[ai]), shapes.get(node.output[0])
            if not (_known(a) and _known(y)):
                raise ValueError(f"{where}: shapes not inferable (A {a}, output {y})")
            total += int(np.prod(y)) * a[-1]
        else:  # Gemm: Y = alpha · A' · B' + beta · C
            a, b = shapes.get(node.input[0]), shapes.get(node.input[1])
            if not (_known(a) and _known(b)):
                raise ValueError(f"{where}: shapes not inferable (A {a}, B {b})")
            attrs = {at.name: at.i for at in node.attribute if at.name in ("transA", "transB")}
            M, K = (a[1], a[0]) if attrs.get("transA") else (a[0], a[1])
            N = b[0] if attrs.get("transB") else b[1]
            total += M * N * K
    return int(total)


def onnx_params(model: Any) -> int:
    """Weights of an ONNX graph: elements of its float/float16/int8/uint8/int32 initializers with more than
    one element (shape and index constants are int64; BatchNorm is usually folded into the convolutions)."""
    import onnx
    from onnx import TensorProto

    proto = onnx.load(str(model)) if isinstance(model, (str, os.PathLike)) else model
    kinds = {TensorProto.FLOAT, TensorProto.FLOAT16, TensorProto.BFLOAT16, TensorProto.DOUBLE,
             TensorProto.INT8, TensorProto.UINT8, TensorProto.INT32}
    total = 0
    for init in proto.graph.initializer:
        n = int(np.prod(init.dims)) if len(init.dims) else 1
        if init.data_type in kinds and n > 1:
            total += n
    return total


# --- the GEMM roof ------------------------------------------------------------------------------------------
def gemm_roof(threads: int | None = None, n: int = 2048, runs: int = 10, dtype: torch.dtype = torch.float32
              ) -> float:
    """Achievable GFLOP/s of this CPU: the median over ``runs`` of ``2·n³ / t`` for ``torch.mm`` of two
    ``n×n`` matrices (after one warm-up). ``threads`` sets ``torch.set_num_threads`` (process-global)."""
    if threads is not None:
        torch.set_num_threads(int(threads))
    a = torch.randn(n, n, dtype=dtype)
    b = torch.randn(n, n, dtype=dtype)
    out = torch.empty(n, n, dtype=dtype)
    torch.mm(a, b, out=out)
    rates = []
    for _ in range(runs):
        t0 = time.perf_counter()
        torch.mm(a, b, out=out)
        rates.append(2.0 * n**3 / (time.perf_counter() - t0) / 1e9)
    return float(np.median(rates))


# --- the benchmark ------------------------------------------------------------------------------------------
def _resolve_target(target: Any) -> Any:
    """A path, a registered model name (built with its default configuration), a model or a runtime."""
    if isinstance(target, (str, os.PathLike)) and not Path(target).exists():
        from ..models import create_model, list_models

        if str(target) in list_models():
            return create_model(str(target))
        raise FileNotFoundError(f"{target}: neither a model/artifact path nor a registered model name")
    return target


def benchmark(path_or_model: Any, threads: int | None = 1, size: tuple[int, int] | None = None,
              runs: int = 100, warmup: int = 10, mode: str = "eager", provider: str | None = None,
              fresh_process: bool = False) -> BenchResult:
    """Benchmark ``path_or_model`` (a model/artifact path, a registered model name, a ``DepthModel`` or a
    :class:`~rtdepth.deploy.runtime.Runtime`) in this process at batch 1.

    ``size = (H, W)`` benchmarks a PyTorch model at another input size (an ONNX graph has a static size:
    re-export it). ``mode``: the PyTorch mode (:data:`rtdepth.deploy.runtime.TORCH_MODES`); ``provider``: the
    ONNX Runtime execution provider. ``fresh_process`` only labels the result (set by the subprocess worker).
    """
    from ..models import count_macs, count_parameters
    from .runtime import Runtime, TorchRuntime, load_runtime

    if runs < 1 or warmup < 0:
        raise ValueError(f"need runs >= 1 and warmup >= 0, got runs={runs}, warmup={warmup}")
    baseline = current_rss_mb()
    target = _resolve_target(path_or_model)
    label = str(target) if isinstance(target, (str, os.PathLike)) else getattr(target, "model_name",
                                                                               type(target).__name__)
    t0 = time.perf_counter()
    if isinstance(target, Runtime):
        rt = target
        if threads is not None and rt.threads != threads:
            raise ValueError(f"{rt.name}: the runtime was built with {rt.threads} threads, not {threads}")
    elif size is not None and not _is_onnx(target):
        model = target if isinstance(target, torch.nn.Module) else None
        if model is None:
            from .artifact import read_artifact
            from .runtime import load_torch_model

            model = load_torch_model(read_artifact(target).file)
        rt = TorchRuntime(model, mode=mode, threads=threads, input_size=size)
    else:
        rt = load_runtime(target, threads=threads, provider=provider, mode=mode)
    if size is not None and tuple(size) != rt.input_size:
        raise ValueError(f"{label}: the ONNX graph's input is static at {rt.input_size[1]}x{rt.input_size[0]}; "
                         f"re-export it with --size {size[1]}x{size[0]} to benchmark that size")
    load_s = time.perf_counter() - t0
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(1, 3, *rt.input_size, generator=gen)
    for _ in range(warmup):
        rt.forward(x)
    times = np.empty(runs, dtype=np.float64)
    cpu = np.empty(runs, dtype=np.float64)
    for i in range(runs):
        c = time.process_time_ns()
        t = time.perf_counter_ns()
        rt.forward(x)
        times[i] = (time.perf_counter_ns() - t) / 1e6
        cpu[i] = (time.process_time_ns() - c) / 1e6
    stats = latency_stats(times)
    peak, source = peak_rss_mb()

    if rt.backend == "torch":
        params, params_source = count_parameters(rt.model), "torch"
        macs, macs_source = count_macs(rt.model, rt.input_size), "torch"
        mode_name, prov = rt.mode, None
        precision = "bf16" if rt.mode in ("bf16", "jit_bf16") else rt.precision
    else:
        params, params_source = onnx_params(rt.path), "onnx_graph"
        macs, macs_source = onnx_macs(rt.path), "onnx_graph"
        mode_name, prov, precision = None, rt.provider, rt.precision
    files = [str(p) for p in rt.files()]
    size_bytes = sum(Path(p).stat().st_size for p in files) if files else None
    return BenchResult(
        model=label, name=rt.name, backend=rt.backend, mode=mode_name, provider=prov, precision=precision,
        threads=rt.threads, input_size=tuple(rt.input_size), runs=runs, warmup=warmup, **stats,
        size_bytes=size_bytes, files=files, params=params, params_source=params_source, macs=macs,
        macs_source=macs_source, gflops=2.0 * macs / (stats["p50_ms"] * 1e6) if macs else None,
        cpu_p50_ms=float(np.median(cpu)),
        peak_rss_mb=peak, baseline_rss_mb=baseline, rss_source=source, fresh_process=fresh_process,
        load_s=load_s, host=host_info(),
        timestamp=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    )


def _is_onnx(target: Any) -> bool:
    if not isinstance(target, (str, os.PathLike)):
        return False
    from .artifact import read_artifact

    return read_artifact(target).format == "onnx"


def benchmark_subprocess(path_or_model: Any, threads: int = 1, size: tuple[int, int] | None = None,
                         runs: int = 100, warmup: int = 10, mode: str = "eager", provider: str | None = None,
                         timeout: float | None = None) -> BenchResult:
    """:func:`benchmark` in a fresh ``python -m rtdepth.deploy.bench`` process with ``threads`` threads
    (``OMP_NUM_THREADS``/``MKL_NUM_THREADS`` set too); an in-memory model is saved to a temporary folder.
    The result's ``peak_rss_mb`` is then that process's high-water mark."""
    with tempfile.TemporaryDirectory(prefix="rtdepth-bench-") as tmp:
        target = path_or_model
        if isinstance(target, torch.nn.Module):
            target = target.save_pretrained(Path(tmp) / "model")
        out = Path(tmp) / "result.json"
        cmd = [sys.executable, "-m", "rtdepth.deploy.bench", str(target), "--threads", str(threads),
               "--runs", str(runs), "--warmup", str(warmup), "--mode", mode, "--out", str(out)]
        if size is not None:
            cmd += ["--size", f"{size[1]}x{size[0]}"]
        if provider is not None:
            cmd += ["--provider", provider]
        env = dict(os.environ)
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
            env[var] = str(threads)
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0 or not out.is_file():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
            raise RuntimeError(f"benchmark of {target} ({mode}, {threads} threads) failed in its subprocess "
                               f"(exit {proc.returncode}): " + " | ".join(tail))
        return BenchResult.from_dict(json.loads(out.read_text()))


def _main(argv: list[str] | None = None) -> int:
    """The subprocess worker: benchmark one configuration and write its JSON to ``--out``."""
    from ..utils import parse_size, write_json_atomic

    p = argparse.ArgumentParser(prog="python -m rtdepth.deploy.bench", description=_main.__doc__)
    p.add_argument("target")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--mode", default="eager")
    p.add_argument("--provider", default=None)
    p.add_argument("--size", default=None)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    res = benchmark(a.target, threads=a.threads, size=parse_size(a.size) if a.size else None, runs=a.runs,
                    warmup=a.warmup, mode=a.mode, provider=a.provider, fresh_process=True)
    write_json_atomic(a.out, res.to_dict())
    return 0


if __name__ == "__main__":
    sys.exit(_main())
