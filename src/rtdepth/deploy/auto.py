"""``backend="auto"``: the fastest installed runtime whose predictions stay within a tolerance of the model's own.

Candidates, for what the artifact's format allows (a PyTorch folder: all three; ONNX: OpenVINO, ONNX Runtime;
an IR: OpenVINO):

1. OpenVINO in bf16 where the CPU computes bf16 natively (AMX / AVX-512-BF16, read from OpenVINO's
   ``OPTIMIZATION_CAPABILITIES``), else in fp32 (an INT8 graph runs in INT8);
2. ONNX Runtime at the graph's precision;
3. PyTorch eager (fp32).

Each candidate is built, checked on one rendered frame against the reference — the fp32 PyTorch model for a
PyTorch folder, else the first fp32 candidate — by the mean relative deviation
``mean |d − d_ref| / d_ref``, and timed over a few calls; the fastest candidate within ``tolerance`` wins.
A PyTorch folder is exported to ONNX once (verified against PyTorch) for the ONNX candidates.
:func:`select_runtime` returns the runtime and a sentence that says what was picked and why.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

DEFAULT_TOLERANCE = 0.01  # mean relative deviation from the reference: "REL changes by <= 1 %"


@dataclass
class Candidate:
    """One runtime tried by :func:`select_runtime`."""

    backend: str
    precision: str | None
    runtime: Any = None
    deviation: float | None = None
    ms: float | None = None
    error: str | None = None

    @property
    def label(self) -> str:
        if self.runtime is not None:
            return f"{self.runtime.name} {self.runtime.precision}"
        return f"{self.backend} {self.precision or ''}".strip()


def _candidates(fmt: str, stored: str) -> list[tuple[str, str | None]]:
    from .backends import available_backends
    from .backends.openvino import native_precisions

    have = available_backends()
    out: list[tuple[str, str | None]] = []
    if "openvino" in have:
        bf16 = "bf16" in native_precisions("CPU") and stored in ("fp32", "bf16")
        out.append(("openvino", "bf16" if bf16 else None))
    if "onnxruntime" in have and fmt in ("torch", "onnx"):
        out.append(("onnxruntime", None))
    if fmt == "torch":
        out.append(("torch", None))
    return out


def _deviation(a: torch.Tensor, ref: torch.Tensor) -> float:
    return float(((a - ref).abs() / ref.abs().clamp_min(1e-6)).mean())


def _time(rt: Any, x: torch.Tensor, runs: int) -> float:
    rt.forward(x)
    ts = []
    for _ in range(runs):
        t = time.perf_counter()
        rt.forward(x)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)) * 1e3


def select_runtime(path_or_model: Any, *, backend: str = "auto", precision: str | None = None,
                   threads: int | None = None, device: str | None = None,
                   tolerance: float = DEFAULT_TOLERANCE, runs: int = 5,
                   session_config: dict[str, str] | None = None) -> tuple[Any, str]:
    """``(runtime, what was chosen and why)`` for ``backend`` ``"auto"`` (see the module docstring) or a named
    backend (then simply :func:`rtdepth.deploy.load_runtime` with ``precision``/``threads``/``device``).
    ``session_config``: ONNX Runtime session entries for an ONNX Runtime candidate (e.g. no spin-waiting)."""
    from .artifact import ArtifactInfo, read_artifact
    from .runtime import Runtime, load_runtime

    if isinstance(path_or_model, Runtime):
        return path_or_model, f"runtime {path_or_model.name} ({path_or_model.precision})"
    def ort(name: str) -> dict[str, Any]:
        return {"session_config": session_config} if session_config and name == "onnxruntime" else {}

    if backend != "auto":
        rt = load_runtime(path_or_model, threads=threads, provider=device, backend=backend, precision=precision,
                          **ort(backend))
        notes = "; ".join(getattr(rt, "notes", []))
        return rt, f"runtime {rt.name} ({rt.precision})" + (f": {notes}" if notes else "")
    if precision is not None:
        raise ValueError("--precision goes with a named backend; 'auto' chooses the precision itself")
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance}")
    source = path_or_model if isinstance(path_or_model, (torch.nn.Module, ArtifactInfo)) else read_artifact(
        path_or_model)
    fmt = "torch" if isinstance(source, torch.nn.Module) else source.format
    stored = "fp32" if isinstance(source, torch.nn.Module) else source.precision
    tmp = None
    exported: ArtifactInfo | None = None
    reference = None
    try:
        if fmt == "torch":
            reference = load_runtime(source, threads=threads, provider=device, backend="torch")
            from .backends.convert import onnx_source

            path, tmp, _ = onnx_source(reference.model, "auto")
            exported = read_artifact(path)
        from .export import verification_samples

        size = reference.input_size if reference is not None else _input_size(source)
        imgs, _ = verification_samples(tuple(size), 1)
        x = imgs[0][None]
        tried: list[Candidate] = []
        for name, prec in _candidates(fmt, stored):
            c = Candidate(name, prec)
            try:
                if name == "torch":
                    c.runtime = reference
                else:
                    c.runtime = load_runtime(exported or source, threads=threads, provider=device, backend=name,
                                             precision=prec, **ort(name))
                out = c.runtime.forward(x)
                if reference is None and c.runtime.precision in ("fp32", stored):
                    reference = c.runtime
                ref_out = reference.forward(x) if reference is not None else out
                c.deviation = _deviation(out, ref_out)
                c.ms = _time(c.runtime, x, runs)
            except (ValueError, ImportError, RuntimeError) as err:  # RuntimeConfigError is a ValueError
                c.error = str(err).splitlines()[0]
            tried.append(c)
        ok = [c for c in tried if c.error is None and c.deviation is not None and c.deviation <= tolerance]
        if not ok:
            raise ValueError("backend auto: no runtime ran within the tolerance: " +
                             "; ".join(f"{c.label}: {c.error or f'deviation {c.deviation:.2%}'}" for c in tried))
        best = min(ok, key=lambda c: c.ms)
        for c in tried:  # release the losers (the reference PyTorch model is dropped unless chosen)
            if c is not best and c.runtime is not None and c.runtime is not best.runtime:
                c.runtime.close()
        if tmp is not None and best.runtime.backend != "torch":
            best.runtime._tmpdir = tmp  # the exported ONNX lives as long as the runtime
            tmp = None
        others = ", ".join(f"{c.label} {c.ms:.1f} ms" if c.error is None and c.ms is not None else
                           f"{c.label}: {c.error}" for c in tried if c is not best)
        notes = "; ".join(getattr(best.runtime, "notes", []))
        why = (f"backend auto: {best.label} ({best.ms:.1f} ms per frame, deviation {best.deviation:.2%} from "
               f"fp32 ≤ {tolerance:.0%})" + (f"; also tried {others}" if others else "") +
               (f"; {notes}" if notes else ""))
        return best.runtime, why
    finally:
        if tmp is not None:
            tmp.cleanup()


def open_model(model: Any, backend: str | None = None, precision: str | None = None,
               threads: int | None = None, device: str | None = None,
               session_config: dict[str, str] | None = None) -> tuple[Any, str | None]:
    """What ``predict``/``eval`` run: ``(model or runtime, a sentence naming the runtime or None)``.

    ``backend`` ``None`` keeps :func:`rtdepth.engine.load_any` (a PyTorch folder runs eager, an ONNX file on ONNX
    Runtime); a named backend or ``"auto"`` goes through :func:`select_runtime`, with an artifact path resolved
    once (a training run folder, a hub id or a registered name is loaded by ``load_any`` first)."""
    from pathlib import Path

    from ..engine import load_any
    from ..models.assets import resolve_model_path, shipped_path
    from .artifact import ArtifactError, read_artifact

    if backend is None:
        if precision is not None:
            raise ValueError("--precision needs --backend (torch, onnxruntime, openvino or auto)")
        return load_any(model), None
    source: Any = None
    if isinstance(model, (str, Path)) and (Path(model).exists() or shipped_path(model) is not None):
        try:
            source = read_artifact(resolve_model_path(model))
        except ArtifactError:
            source = None  # a run folder and the like: load_any knows them
    if source is None:
        source = load_any(model)
    return select_runtime(source, backend=backend, precision=precision, threads=threads, device=device,
                          session_config=session_config)


def _input_size(info: Any) -> tuple[int, int]:
    if info.input_size is None:
        raise ValueError(f"{info.path}: the artifact does not record its input size")
    return tuple(info.input_size)


__all__ = ["DEFAULT_TOLERANCE", "open_model", "select_runtime"]
