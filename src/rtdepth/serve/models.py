"""The models a service holds: loaded once, named, described.

``MODEL`` arguments are paths (model folder, run folder, ONNX file or artifact, router folder), shipped model
names, or ``NAME=PATH``; the name defaults to the folder or file stem. Without a backend a model is loaded with
:func:`rtdepth.engine.inference.load_any` (a PyTorch folder runs eager, an ONNX file on ONNX Runtime); with one
(``torch``, ``onnxruntime``, ``openvino`` or ``auto``) through :func:`rtdepth.deploy.auto.open_model`, the
runtime ``rtdepth predict --backend`` uses, and the sentence naming the runtime is kept for ``/v1/models``.

What ``/v1/models`` publishes about a model's origin is :func:`public_source`: the shipped model's name or the
file/folder name only — never a path of the server's file system.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from ..deploy.artifact import read_artifact
from ..deploy.auto import open_model
from ..deploy.backends.onnxruntime import NO_SPIN
from ..models.predict import uses_focal
from ..route.experts import expert_runtime
from ..engine.inference import load_any, native_size
from ..models.assets import ASSETS, resolve_model_path
from .errors import ServeError
from .extras import is_router


def public_source(source: Any) -> str:
    """What a client may learn of where a model came from: ``shipped:NAME`` for a shipped model, the last
    path component (``speed.onnx``, ``run_3/model`` for a run folder's ``model/``) for a file or folder, the
    class name for an in-memory object."""
    if not isinstance(source, (str, os.PathLike)):
        return type(source).__name__
    p = Path(os.fspath(source))
    try:
        resolved = p.resolve()
        if resolved.parent == ASSETS.resolve():
            return f"shipped:{resolved.name}"
    except OSError:
        pass
    if not p.exists() and len(p.parts) == 1:  # a bare name (a shipped model or a registry name)
        return f"shipped:{p.name}" if (ASSETS / p.name).is_dir() else p.name
    if p.name == "model" and p.parent.name:
        return f"{p.parent.name}/model"
    return p.name or str(p)


@dataclass
class ServedModel:
    """One loaded model, its name, where it came from (:func:`public_source`) and what runs it."""

    name: str
    model: Any
    source: str
    runtime: str | None = None  # the sentence open_model returned (None: loaded as is)

    def describe(self) -> dict[str, Any]:
        m = self.model
        H, W = native_size(m)
        info: dict[str, Any] = {"name": self.name, "source": self.source,
                                "kind": getattr(m, "model_name", None) or type(m).__name__,
                                "input_size": {"height": H, "width": W},
                                "router": is_router(m),
                                "backend": getattr(m, "backend", None) or "torch",
                                "precision": getattr(m, "precision", None) or "fp32",
                                "runtime": self.runtime,
                                # how the camera is used: canonical (the focal sets the metric scale) or fixed
                                "camera": "canonical" if uses_focal(m) else "fixed"}
        if is_router(m) and isinstance(getattr(m, "experts", None), list):
            info["experts"] = list(m.experts)  # in the order of the route panel's probabilities
        if is_router(m) and isinstance(getattr(m, "expert_list", None), list):  # what each expert runs on
            runs = [{"name": e.name, "backend": getattr(e.model, "backend", None) or "torch",
                     "precision": getattr(e.model, "precision", None) or "fp32"} for e in m.expert_list]
            info["expert_runtimes"] = runs
            if len({(r["backend"], r["precision"]) for r in runs}) == 1:
                info["backend"], info["precision"] = runs[0]["backend"], runs[0]["precision"]
        for key in ("min_depth", "max_depth"):
            value = getattr(m, key, None)
            if value is None:
                value = getattr(getattr(m, "config", None), key, None)
                if value is None and isinstance(getattr(m, "config", None), Mapping):
                    value = m.config.get(key)
            info[key] = float(value) if isinstance(value, (int, float)) else None
        return info


def parse_model_arg(arg: str) -> tuple[str | None, str]:
    """``"NAME=PATH"`` → ``(NAME, PATH)``; ``"PATH"`` → ``(None, PATH)`` (a ``=`` inside a path is kept)."""
    name, sep, path = arg.partition("=")
    if sep and name and os.sep not in name and not Path(arg).exists():
        return name, path
    return None, arg


def _default_name(path: str) -> str:
    p = Path(path)
    if p.is_dir() and p.name == "model" and p.parent.name:  # a run folder's model/
        return p.parent.name
    return p.stem if p.suffix else p.name


# ONNX Runtime's intra-op threads spin-wait after each run by default; between a service's requests that burns
# the cores the event loop, decoding and encoding need (2 threads, 5 ms between calls, on 2 shared EPYC cores:
# 31 ms of CPU per call spinning against 15 ms without; ``benchmarks/serve_overhead.py`` measures it): the
# service opens every session with the deploy layer's NO_SPIN


def load_model(obj: Any, backend: str | None = None, precision: str | None = None,
               threads: int | None = None) -> tuple[Any, str | None]:
    """``(model or runtime, sentence naming the runtime or None)`` — ``load_any`` without a backend."""
    if backend is None:
        if precision is not None:
            raise ValueError("precision needs a backend (torch, onnxruntime, openvino or auto)")
        if _is_onnx(obj):  # its own runtime, ONNX Runtime, but without spin-waiting
            return open_model(obj, "onnxruntime", threads=threads, session_config=NO_SPIN)
        return load_any(obj), None
    if _is_router(obj):
        return router_on_backend(obj, backend, precision, threads)
    return open_model(obj, backend, precision, threads, session_config=NO_SPIN)


def router_on_backend(obj: Any, backend: str, precision: str | None = None,
                      threads: int | None = None) -> tuple[Any, str]:
    """A router (folder, shipped name, or a loaded one) with every expert on ``backend`` at ``precision`` with
    ``threads`` (:func:`rtdepth.route.experts.expert_runtime`, as ``rtdepth perceive --backend`` runs them),
    converted now rather than on an expert's first pick, so no request pays an export and a failure stops the
    start-up; the embedder and the policy stay in PyTorch. Returns ``(router, sentence naming the runtimes)``."""
    router = obj if is_router(obj) else load_any(obj)
    experts = getattr(router, "expert_list", None)
    if not isinstance(experts, list):
        raise ValueError(f"{type(router).__name__}: a router without an expert list cannot run on backend "
                         f"{backend}")
    for e in experts:
        e.model = expert_runtime(e.model, backend, threads, precision)
    runs = ", ".join(f"{e.name} on {getattr(e.model, 'name', type(e.model).__name__)} "
                     f"({getattr(e.model, 'precision', 'fp32')})" for e in experts)
    return router, f"router: experts {runs}; embedder and policy in PyTorch"


def _is_onnx(obj: Any) -> bool:
    """Whether ``obj`` is a path to an ONNX file or artifact (what ``load_any`` would run on ONNX Runtime)."""
    if not isinstance(obj, (str, os.PathLike)):
        return False
    try:
        return read_artifact(resolve_model_path(obj)).format == "onnx"
    except (FileNotFoundError, ValueError):
        return False


def _is_router(obj: Any) -> bool:
    if is_router(obj):
        return True
    if not isinstance(obj, (str, os.PathLike)):
        return False
    try:
        path = resolve_model_path(obj)
    except FileNotFoundError:
        return False
    return any((folder / "router.json").is_file() for folder in (path, path / "model"))


class ModelSet:
    """Named models; the first is the default. ``backend``/``precision``/``threads``: see :func:`load_model`."""

    def __init__(self, models: Mapping[str, Any] | Iterable[str | tuple[str, Any]], backend: str | None = None,
                 precision: str | None = None, threads: int | None = None):
        self._models: dict[str, ServedModel] = {}
        items = models.items() if isinstance(models, Mapping) else models
        for item in items:
            if isinstance(item, tuple):
                name, obj = item
                source = obj
            else:
                name, obj = parse_model_arg(str(item))
                source = obj
                name = name or _default_name(obj)
            if name in self._models:
                raise ValueError(f"two models are named {name!r}; name them with NAME=PATH")
            try:
                model, runtime = load_model(obj, backend, precision, threads)
                native_size(model)
            except (FileNotFoundError, ValueError, OSError, KeyError, ImportError) as err:
                raise ValueError(f"model {name!r}: {err}") from None
            self._models[name] = ServedModel(name, model, public_source(source), runtime)
        if not self._models:
            raise ValueError("give at least one model")

    @property
    def default(self) -> str:
        return next(iter(self._models))

    def names(self) -> list[str]:
        return list(self._models)

    def get(self, name: str | None) -> ServedModel:
        """The model called ``name`` (the default for ``None``/empty); 404 naming the known ones otherwise."""
        key = name or self.default
        if key not in self._models:
            raise ServeError(404, f"model: no model named {key!r}; this service has {', '.join(self._models)}")
        return self._models[key]

    def describe(self) -> list[dict[str, Any]]:
        return [{**m.describe(), "default": n == self.default} for n, m in self._models.items()]
