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

    schema, model (what was loaded), name (runtime: torch/jit, onnxruntime/CPUExecutionProvider, openvino/CPU),
    backend ("torch"|"onnxruntime"|"openvino"), mode (PyTorch mode or null), provider (ONNX Runtime provider,
    OpenVINO device, or null), device ("cpu"|"cuda"|OpenVINO device),
    precision ("fp32"|"fp16"|"int8"|"bf16": what ran), requested_precision (what was asked, null: the
    artifact's), notes [why they differ], threads, input_size [H, W], batch (1), runs, warmup,
    p50_ms, p90_ms, p99_ms, mean_ms, min_ms, max_ms, std_ms, fps,
    cpu_p50_ms (median CPU time of this process per call, all threads: on a shared machine the time the
    work itself took, without waiting for a core),
    size_bytes (files loaded; null for an in-memory model), files [paths],
    params, params_source ("torch"|"onnx_graph"|"ir_graph"), macs, macs_source (the same), gflops,
    peak_rss_mb, baseline_rss_mb, rss_source ("VmHWM"|"ru_maxrss"), fresh_process (bool),
    load_s (building the runtime, incl. tracing/compiling/exporting), host {cpu, cores, isa (the CPU's
    AVX-512 / AMX / bf16 flags), python, torch, onnxruntime, openvino},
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


class BenchError(RuntimeError):
    """A benchmark could not run (bad target or option, or its subprocess failed); the message is one line."""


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
    device: str = "cpu"
    requested_precision: str | None = None
    notes: list[str] = field(default_factory=list)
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
    versions: dict[str, str | None] = {}
    for lib in ("onnxruntime", "openvino"):
        try:
            versions[lib] = __import__(lib).__version__
        except ImportError:
            versions[lib] = None
    return {"cpu": cpu, "cores": os.cpu_count(), "isa": cpu_isa(), "python": platform.python_version(),
            "torch": torch.__version__, **versions}


ISA_FLAGS = ("avx2", "avx512f", "avx512_vnni", "avx512_bf16", "avx512_fp16", "amx_tile", "amx_bf16", "amx_int8")


def cpu_isa() -> list[str]:
    """The vector / matrix extensions of this CPU that decide int8 and bf16 speed (from /proc/cpuinfo)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                return [f for f in ISA_FLAGS if f in flags]
    except OSError:
        pass
    return []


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


# --- ONNX Runtime's operator profile ------------------------------------------------------------------------
def ort_op_profile(path: str | os.PathLike, threads: int = 1, runs: int = 30, warmup: int = 10,
                   split_conv: bool = False) -> dict[str, Any]:
    """Where an ONNX model's time goes in ONNX Runtime (CPU provider, ``ORT_ENABLE_ALL``): the per-node kernel
    times of ORT's own profiler, summed by operator type over ``warmup + runs`` calls and divided by them.

    Returns ``{"total_ms", "calls", "ops": [[op type, ms per call, nodes per call], …]}`` (slowest first).
    ``split_conv`` names convolutions ``Conv depthwise`` / ``Conv dense`` (``FusedConv`` too) by their
    ``group`` attribute in the optimised graph. One parser for every benchmark script."""
    import collections

    import onnx
    import onnxruntime as ort

    with tempfile.TemporaryDirectory(prefix="rtdepth-prof-") as tmp:
        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
        so.log_severity_level = 3
        so.enable_profiling = True
        so.profile_file_prefix = str(Path(tmp) / "ort")
        opt = Path(tmp) / "optimized.onnx"
        if split_conv:
            so.optimized_model_filepath = str(opt)
        sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        inp = sess.get_inputs()[0]
        shape = [d if isinstance(d, int) else 1 for d in inp.shape]
        dtype = np.float16 if inp.type == "tensor(float16)" else np.float32
        x = np.random.default_rng(0).random(shape).astype(dtype)
        calls = int(warmup) + int(runs)
        for _ in range(calls):
            sess.run(None, {inp.name: x})
        events = json.loads(Path(sess.end_profiling()).read_text())
        groups: dict[str, int] = {}
        if split_conv:
            graph = onnx.load(str(opt)).graph
            groups = {n.name: next((a.i for a in n.attribute if a.name == "group"), 1) for n in graph.node}
    ms: dict[str, float] = collections.defaultdict(float)
    nodes: collections.Counter = collections.Counter()
    for e in events:
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            op, name = e["args"]["op_name"], e["name"][:-len("_kernel_time")]
            if split_conv and "Conv" in op and op != "ConvTranspose":
                op += " depthwise" if groups.get(name, 1) > 1 else " dense"
            ms[op] += e["dur"] / calls / 1000.0
            nodes[op] += 1
    rows = sorted(([op, v, nodes[op] // calls] for op, v in ms.items()), key=lambda r: -r[1])
    return {"total_ms": float(sum(ms.values())), "calls": calls, "ops": rows}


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
    """A path (resolved once into an ``ArtifactInfo``), a registered model name (built with its default
    configuration), a model or a runtime."""
    if isinstance(target, (str, os.PathLike)):
        if not Path(target).exists():
            from ..models import create_model, list_models

            if str(target) in list_models():
                return create_model(str(target))
            raise FileNotFoundError(f"{target}: neither a model/artifact path nor a registered model name")
        from .artifact import read_artifact

        return read_artifact(target)
    return target


def build_runtime(target: Any, *, threads: int | None = 1, size: tuple[int, int] | None = None,
                  mode: str = "eager", provider: str | None = None, backend: str | None = None,
                  precision: str | None = None) -> Any:
    """The :class:`~rtdepth.deploy.runtime.Runtime` that :func:`benchmark` measures: ``target`` resolved once
    (:func:`_resolve_target`), built by its backend. ``size`` re-sizes a PyTorch model (an ONNX graph or IR
    has a static size: re-export it)."""
    from .artifact import ArtifactInfo
    from .backends import default_backend, get_backend
    from .runtime import Runtime, load_runtime

    source = _resolve_target(target)
    if isinstance(source, Runtime):
        if threads is not None and source.threads != threads:
            raise ValueError(f"{source.name}: the runtime was built with {source.threads} threads, not {threads}")
        return source
    fmt = source.format if isinstance(source, ArtifactInfo) else "torch"
    name = backend or default_backend(fmt)
    if size is not None and name == "torch":
        return get_backend("torch").build(source, threads=threads, device=provider, precision=precision,
                                          mode=mode, input_size=tuple(size))
    rt = load_runtime(source, threads=threads, provider=provider, mode=mode, backend=name, precision=precision)
    if size is not None and tuple(size) != rt.input_size:
        raise ValueError(f"{getattr(source, 'path', target)}: the {fmt} graph's input is static at "
                         f"{rt.input_size[1]}x{rt.input_size[0]}; re-export it with --size {size[1]}x{size[0]} "
                         f"to benchmark that size")
    return rt


def benchmark(path_or_model: Any, threads: int | None = 1, size: tuple[int, int] | None = None,
              runs: int = 100, warmup: int = 10, mode: str = "eager", provider: str | None = None,
              fresh_process: bool = False, *, backend: str | None = None,
              precision: str | None = None) -> BenchResult:
    """Benchmark ``path_or_model`` (a model/artifact path, a registered model name, a ``DepthModel`` or a
    :class:`~rtdepth.deploy.runtime.Runtime`) in this process at batch 1.

    ``backend`` (``torch``, ``onnxruntime``, ``openvino``; ``None``: the artifact's own) and ``precision``
    choose the runtime (:func:`rtdepth.deploy.load_runtime`); ``size = (H, W)`` benchmarks a PyTorch model at
    another input size. ``mode``: the PyTorch mode; ``provider``: the device or ONNX Runtime execution
    provider. ``fresh_process`` only labels the result (set by the subprocess worker).
    """
    if runs < 1 or warmup < 0:
        raise ValueError(f"need runs >= 1 and warmup >= 0, got runs={runs}, warmup={warmup}")
    baseline = current_rss_mb()
    label = str(path_or_model) if isinstance(path_or_model, (str, os.PathLike)) else getattr(
        path_or_model, "model_name", type(path_or_model).__name__)
    t0 = time.perf_counter()
    rt = build_runtime(path_or_model, threads=threads, size=size, mode=mode, provider=provider, backend=backend,
                       precision=precision)
    load_s = time.perf_counter() - t0
    times, cpu = time_runtime(rt, runs, warmup)
    stats = latency_stats(times)
    peak, source = peak_rss_mb()
    g = rt.graph_stats()
    files = [str(p) for p in rt.files()]
    size_bytes = sum(Path(p).stat().st_size for p in files) if files else None
    return BenchResult(
        model=label, name=rt.name, backend=rt.backend, mode=getattr(rt, "mode", None) if rt.backend == "torch"
        else None, provider=getattr(rt, "provider", None) or (rt.device if rt.backend == "openvino" else None),
        precision=rt.precision, threads=rt.threads, input_size=tuple(rt.input_size), runs=runs, warmup=warmup,
        **stats, size_bytes=size_bytes, files=files, params=g["params"], params_source=g["params_source"],
        macs=g["macs"], macs_source=g["macs_source"],
        gflops=2.0 * g["macs"] / (stats["p50_ms"] * 1e6) if g["macs"] else None,
        cpu_p50_ms=float(np.median(cpu)), device=str(getattr(rt, "device", "cpu")),
        requested_precision=precision, notes=list(getattr(rt, "notes", [])),
        peak_rss_mb=peak, baseline_rss_mb=baseline, rss_source=source, fresh_process=fresh_process,
        load_s=load_s, host=host_info(),
        timestamp=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    )


def time_runtime(rt: Any, runs: int, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """``(wall ms, process CPU ms)`` per call of ``rt.forward`` on one fixed rendered-noise input at its native
    size, after ``warmup`` untimed calls."""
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
    return times, cpu


def benchmark_subprocess(path_or_model: Any, threads: int = 1, size: tuple[int, int] | None = None,
                         runs: int = 100, warmup: int = 10, mode: str = "eager", provider: str | None = None,
                         timeout: float | None = None, *, backend: str | None = None,
                         precision: str | None = None) -> BenchResult:
    """:func:`benchmark` in a fresh ``python -m rtdepth.deploy.bench`` process with ``threads`` threads
    (``OMP_NUM_THREADS``/``MKL_NUM_THREADS`` set too); an in-memory model is saved to a temporary folder.
    The result's ``peak_rss_mb`` is then that process's high-water mark. A failure raises :class:`BenchError`
    with the worker's one-line reason (an unexpected crash: the last line of its traceback)."""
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
        if backend is not None:
            cmd += ["--backend", backend]
        if precision is not None:
            cmd += ["--precision", precision]
        env = dict(os.environ)
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
            env[var] = str(threads)
        try:
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise BenchError(f"benchmark of {target}: no result after {timeout:g} s") from None
        data = json.loads(out.read_text()) if out.is_file() else None
        if proc.returncode != 0 or data is None or "error" in data:
            if data is not None and "error" in data:
                reason = data["error"]
            else:  # a crash: the exception line of the traceback, not the whole of it
                lines = [ln for ln in (proc.stderr or proc.stdout or "").strip().splitlines() if ln.strip()]
                reason = lines[-1] if lines else f"exit status {proc.returncode}"
            raise BenchError(f"{target}: {reason}")
        return BenchResult.from_dict(data)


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
    p.add_argument("--backend", default=None)
    p.add_argument("--precision", default=None)
    p.add_argument("--size", default=None)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    try:
        res = benchmark(a.target, threads=a.threads, size=parse_size(a.size) if a.size else None, runs=a.runs,
                        warmup=a.warmup, mode=a.mode, provider=a.provider, fresh_process=True, backend=a.backend,
                        precision=a.precision)
    except (ValueError, FileNotFoundError, ImportError, OSError) as err:  # ArtifactError, RuntimeConfigError too
        write_json_atomic(a.out, {"error": " ".join(str(err).split())})
        return 2
    except Exception as err:  # noqa: BLE001 - a model that loads but fails to run: one line to the parent
        msg = " ".join(str(err).split())[:500]
        write_json_atomic(a.out, {"error": f"{type(err).__name__}: {msg}"})
        return 1
    write_json_atomic(a.out, res.to_dict())
    return 0


if __name__ == "__main__":
    sys.exit(_main())
