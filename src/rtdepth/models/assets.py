"""Shipped models by name: the folders under ``rtdepth/assets/models/``, found from any working directory.

A name such as ``speed_real_indoor`` is accepted wherever a model folder is (``load_model``, ``load_any`` and so
``rtdepth predict / eval / serve / slam --depth``, ``model.init=...``, a router's expert references). A path that
exists always wins over a shipped name, so a local folder called like a shipped model is still yours.

Kinds, told apart by the file each folder holds: ``depth`` (``config.json`` with ``rtdepth_model``: a depth
network), ``router`` (``router.json``), ``perception`` (``config.json`` of an assessor or restorer).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "models"
KINDS = ("depth", "router", "perception")

__all__ = ["ASSETS", "KINDS", "resolve_model_path", "shipped_kind", "shipped_models", "shipped_path"]


def shipped_path(name: str | os.PathLike) -> Path | None:
    """The folder of the shipped model ``name``, or None (``name`` must be a bare folder name)."""
    text = os.fspath(name)
    if not text or "/" in text or "\\" in text or text.startswith("."):
        return None
    p = ASSETS / text
    return p if p.is_dir() else None


def shipped_kind(folder: Path) -> str | None:
    """``depth``, ``router`` or ``perception`` for a shipped folder (None when it is none of them)."""
    if (folder / "router.json").is_file():
        return "router"
    cfg = folder / "config.json"
    if not cfg.is_file():
        return None
    try:
        data = json.loads(cfg.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return "depth" if isinstance(data, dict) and "rtdepth_model" in data else "perception"


def shipped_models(kind: str | None = "depth") -> list[str]:
    """The names of the shipped models of ``kind`` (None: all), sorted."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)} or None, got {kind!r}")
    if not ASSETS.is_dir():
        return []
    return sorted(p.name for p in ASSETS.iterdir() if p.is_dir() and (kind is None or shipped_kind(p) == kind))


def resolve_model_path(path_or_name: str | os.PathLike, what: str = "model") -> Path:
    """``path_or_name`` as a path when it exists, else the shipped model of that name; ``FileNotFoundError``
    naming both and listing the shipped depth models and routers otherwise."""
    p = Path(os.fspath(path_or_name))
    if p.exists():
        return p
    shipped = shipped_path(path_or_name)
    if shipped is not None:
        return shipped
    names = shipped_models("depth") + shipped_models("router")
    raise FileNotFoundError(f"{p}: no such {what} folder or file here (so not a model folder), and not a shipped "
                            f"model (shipped: {', '.join(names) or 'none'})")
