"""The table of runtime backends: each turns an :class:`~rtdepth.deploy.artifact.ArtifactInfo` (or an in-memory
``DepthModel``) into a :class:`~rtdepth.deploy.runtime.Runtime`.

* ``torch`` — runs a PyTorch folder or a ``DepthModel``; precisions fp32, bf16 (autocast), fp16 (CUDA only);
  devices ``cpu``, ``cuda``.
* ``onnxruntime`` — runs ONNX (a PyTorch folder is exported on load); the graph's precision (fp32, fp16,
  INT8 QDQ); providers ``cpu``, ``cuda``, ``tensorrt`` (fp16 engines from an fp32 graph).
* ``openvino`` — runs an IR or ONNX (a PyTorch folder is exported on load); fp32, bf16 (precision hint),
  fp16 (hint, GPU/ARM), the graph's INT8 (NNCF); devices ``CPU``, ``GPU``.

A backend is one module of this package with

* ``NAME`` (the backend's name), ``FORMATS`` (artifact formats it runs directly), ``PRECISIONS``;
* ``is_available() -> bool`` (its library imports);
* ``build(source, *, threads, device, precision, mode, **options) -> Runtime`` where ``source`` is an
  ``ArtifactInfo`` or a ``DepthModel``; it raises :class:`~rtdepth.deploy.runtime.RuntimeConfigError` naming
  what it cannot honour (a precision, a device, a format).

Adding a backend is adding a module and one line to :data:`BACKENDS` (or :func:`register_backend`).
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: backend name -> module (relative to this package, or absolute for a plug-in)
BACKENDS: dict[str, str] = {"torch": ".pytorch", "onnxruntime": ".onnxruntime", "openvino": ".openvino"}
#: the backend that runs each artifact format when none is asked for
DEFAULT_FOR_FORMAT = {"torch": "torch", "onnx": "onnxruntime", "openvino": "openvino"}
#: what ``pip install`` brings each backend's library
EXTRAS = {"torch": None, "onnxruntime": "rtdepth[onnx]", "openvino": "rtdepth[openvino]"}


def register_backend(name: str, module: str) -> None:
    """Add (or replace) backend ``name`` implemented by the importable ``module``."""
    BACKENDS[name] = module


def list_backends() -> list[str]:
    """Every registered backend, installed or not."""
    return list(BACKENDS)


def _module(name: str) -> ModuleType:
    from ..errors import RuntimeConfigError

    if name not in BACKENDS:
        raise RuntimeConfigError(f"unknown backend {name!r}; choose one of {list(BACKENDS)}")
    mod = BACKENDS[name]
    return importlib.import_module(mod, __name__) if mod.startswith(".") else importlib.import_module(mod)


def get_backend(name: str) -> ModuleType:
    """The module of backend ``name``; a backend whose library is not installed raises
    :class:`~rtdepth.deploy.runtime.RuntimeConfigError` saying what to install."""
    from ..errors import RuntimeConfigError

    module = _module(name)
    if not module.is_available():
        extra = EXTRAS.get(name)
        raise RuntimeConfigError(f"backend {name!r} is not installed here" +
                                 (f" (pip install '{extra}')" if extra else ""))
    return module


def available_backends() -> list[str]:
    """The registered backends whose library imports here, in :data:`BACKENDS` order."""
    return [n for n in BACKENDS if _module(n).is_available()]


def default_backend(fmt: str) -> str:
    """The backend that runs artifact format ``fmt`` by default."""
    return DEFAULT_FOR_FORMAT[fmt]


__all__ = ["BACKENDS", "DEFAULT_FOR_FORMAT", "available_backends", "default_backend", "get_backend",
           "list_backends", "register_backend"]
