"""Deploy: artifacts, ONNX export (verified on real samples), one runtime interface over a table of backends
(PyTorch, ONNX Runtime, OpenVINO: :mod:`rtdepth.deploy.backends`), the benchmark harness, and compression
(FP16, INT8 for ONNX Runtime and through NNCF for OpenVINO, bf16, pruning; ``compress``/``quantize``/``prune``).

Imports are lazy (PEP 562 ``__getattr__``) so that ``import rtdepth.deploy`` works without ``onnx``,
``onnxruntime`` or ``openvino`` installed; the error comes when a function that needs them is used. Importing
this package registers the ``.onnx``/``.xml`` loaders of :func:`rtdepth.engine.load_any`, so ``eval``/``predict``
accept ONNX files, OpenVINO IRs and artifact folders.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> submodule
_NAMES = {
    "ArtifactError": "artifact",
    "ArtifactInfo": "artifact",
    "read_artifact": "artifact",
    "write_artifact": "artifact",
    "write_sidecar": "artifact",
    "ExportReport": "export",
    "ExportError": "export",
    "export_onnx": "export",
    "verification_samples": "export",
    "verify_onnx": "export",
    "Verification": "export",
    "Runtime": "runtime",
    "TorchRuntime": "backends.pytorch",
    "OnnxRuntime": "backends.onnxruntime",
    "OpenVinoRuntime": "backends.openvino",
    "RuntimeConfigError": "runtime",
    "load_runtime": "runtime",
    "available_providers": "backends.onnxruntime",
    "list_backends": "backends",
    "available_backends": "backends",
    "select_runtime": "auto",
    "BenchResult": "bench",
    "BenchError": "bench",
    "build_runtime": "bench",
    "benchmark": "bench",
    "benchmark_subprocess": "bench",
    "onnx_macs": "bench",
    "gemm_roof": "bench",
}
# compression modules: their public names (``__all__``) are re-exported when they exist, except a name
# equal to a module's (use ``rtdepth.deploy.compress.compress`` for the function)
_OPTIONAL_MODULES = ("compress", "quantize", "ov_quantize", "prune", "sparse")


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        module = importlib.import_module(f"{__name__}.{_NAMES[name]}")
        return getattr(module, name)
    for mod_name in _OPTIONAL_MODULES:
        try:
            module = importlib.import_module(f"{__name__}.{mod_name}")
        except ModuleNotFoundError as err:
            if err.name != f"{__name__}.{mod_name}":
                raise
            continue
        # a name that is also a submodule (``compress``) always means the submodule: Python binds the
        # submodule over the package attribute on import, so re-exporting the function would be unstable
        if name in getattr(module, "__all__", ()) and name not in _OPTIONAL_MODULES:
            return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_NAMES))


__all__ = sorted(_NAMES)
