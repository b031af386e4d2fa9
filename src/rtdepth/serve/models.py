"""The models a service holds: loaded once with :func:`rtdepth.engine.inference.load_any`, named, described.

``MODEL`` arguments are paths (model folder, run folder, ONNX file or artifact, router folder), shipped model
names, or ``NAME=PATH``; the name defaults to the folder or file stem.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from ..engine.inference import load_any, native_size
from .errors import ServeError


@dataclass
class ServedModel:
    """One loaded model, its name and where it came from."""

    name: str
    model: Any
    source: str

    def describe(self) -> dict[str, Any]:
        m = self.model
        H, W = native_size(m)
        info: dict[str, Any] = {"name": self.name, "source": self.source,
                                "kind": getattr(m, "model_name", None) or type(m).__name__,
                                "input_size": {"height": H, "width": W},
                                "router": callable(getattr(m, "decide", None))}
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


class ModelSet:
    """Named models; the first is the default."""

    def __init__(self, models: Mapping[str, Any] | Iterable[str | tuple[str, Any]]):
        self._models: dict[str, ServedModel] = {}
        items = models.items() if isinstance(models, Mapping) else models
        for item in items:
            if isinstance(item, tuple):
                name, obj = item
                source = obj if isinstance(obj, (str, os.PathLike)) else type(obj).__name__
            else:
                name, obj = parse_model_arg(str(item))
                source = obj
                name = name or _default_name(obj)
            if name in self._models:
                raise ValueError(f"two models are named {name!r}; name them with NAME=PATH")
            try:
                model = load_any(obj)
                native_size(model)
            except (FileNotFoundError, ValueError, OSError, KeyError) as err:
                raise ValueError(f"model {name!r}: {err}") from None
            self._models[name] = ServedModel(name, model, os.fspath(source) if isinstance(
                source, (str, os.PathLike)) else str(source))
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
