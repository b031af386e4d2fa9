"""What the ONNX-running backends share: a PyTorch source exported to a temporary ONNX file, kept alive as
long as the runtime over it."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any, Callable

from ..artifact import ArtifactInfo
from ..errors import RuntimeConfigError
from ..runtime import load_torch_model


def onnx_source(source: Any, where: str) -> tuple[Path, tempfile.TemporaryDirectory | None, Any]:
    """``(ONNX file, temporary folder holding it or None, the PyTorch model or None)`` for a backend that runs
    ONNX: an ONNX artifact as is; a PyTorch folder or ``DepthModel`` exported (and verified against PyTorch) into
    a temporary folder that the caller keeps alive as long as the runtime."""
    if isinstance(source, ArtifactInfo) and source.format == "onnx":
        return source.file, None, None
    if isinstance(source, ArtifactInfo) and source.format != "torch":
        raise RuntimeConfigError(f"{source.path}: {where} cannot run a {source.format!r} artifact")
    from ..export import export_onnx

    model = load_torch_model(source.file) if isinstance(source, ArtifactInfo) else source
    tmp = tempfile.TemporaryDirectory(prefix="rtdepth-export-")
    path = Path(tmp.name) / "model.onnx"
    try:
        export_onnx(model, path, num_samples=1,
                    source_model=str(source.path) if isinstance(source, ArtifactInfo) else None)
    except Exception:
        tmp.cleanup()
        raise
    return path, tmp, model


def keep_export_alive(build: Callable[[], Any], tmp: tempfile.TemporaryDirectory | None) -> Any:
    """``build()`` — a runtime over a file that may live in ``tmp`` (:func:`onnx_source`'s export) — holding
    ``tmp`` for the runtime's lifetime; ``tmp`` is removed at once when the build fails."""
    try:
        rt = build()
    except Exception:
        if tmp is not None:
            tmp.cleanup()
        raise
    rt._tmpdir = tmp
    return rt
