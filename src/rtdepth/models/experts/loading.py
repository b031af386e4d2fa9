"""Loading an expert's transformers model: from a local weights folder, a hub id (or the Hugging Face cache
when the hub cannot be reached), or a config dict with random weights; errors say where to put the files."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import torch
from torch import nn

from ...utils import read_json_object
from .hub import hub_offline_reason, offline_flag
from .preprocess import PREPROCESSOR_NAME
from .variants import FAMILIES, VARIANTS

DEFAULT = "default"
"""``weights="default"``: the variant's official hub id."""

WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin",
                "pytorch_model.bin.index.json")
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


def require_transformers():
    """Import ``transformers`` or fail with the install hint."""
    try:
        import transformers
    except ImportError as err:
        raise ImportError("rtdepth foundation experts (Depth Anything V2, ZoeDepth, DPT) need the optional "
                          "'transformers' package: pip install rtdepth[hf]") from err
    return transformers


def _missing_weights_error(name: str, source: str, reason: str) -> FileNotFoundError:
    v = VARIANTS[name]
    flag = offline_flag()
    hub = (f"HF_HUB_OFFLINE={flag} is set, so the hub is not contacted (unset it on a machine with internet to "
           f"download {v.hub_id!r})" if flag is not None else
           f"with internet access, weights={v.hub_id!r} (the default) downloads them into the Hugging Face cache")
    folder = f"weights/{v.hub_id.split('/')[-1]}"
    return FileNotFoundError(
        f"{name}: no weights at {source!r} ({reason}). Put the Hugging Face files in a local folder — "
        f"config.json, model.safetensors (or pytorch_model.bin) and preprocessor_config.json, the layout "
        f"from_pretrained expects — e.g. `huggingface-cli download {v.hub_id} --local-dir {folder}` on a machine "
        f"with internet, then create_model({name!r}, weights={folder!r}). {hub}. For random weights (tests, "
        f"latency) pass weights=None, optionally with hf_config={{...}}.")


def load_pretrained(name: str, source: str) -> tuple[nn.Module, dict[str, Any] | None, str]:
    """``(hf_model, preprocessor_config or None, source)`` from a local folder or a hub id (from the Hugging Face
    cache only when the hub cannot be reached: :func:`~rtdepth.models.experts.hub.hub_offline_reason`)."""
    v = VARIANTS[name]
    fam = FAMILIES[v.family]
    path = Path(source).expanduser()
    if path.is_dir():
        if not (path / "config.json").is_file():
            raise _missing_weights_error(name, source, f"the folder {path} has no config.json")
        if not any((path / f).is_file() for f in WEIGHT_FILES):
            raise _missing_weights_error(name, source, f"the folder {path} has none of {list(WEIGHT_FILES)}")
        where = str(path / "config.json")
    elif path.exists():
        raise _missing_weights_error(name, source, f"{path} is a file, not a folder")
    elif not _HUB_ID.match(source) or source.startswith("."):
        raise _missing_weights_error(name, source, "no such folder")
    else:
        where = f"hub:{source}"
    location = str(path) if path.is_dir() else source
    # a hub id without a reachable hub: the Hugging Face cache only, decided at once (no client retries), and
    # an uncached id fails before transformers is even imported
    offline = None if path.is_dir() else hub_offline_reason()
    local = {"local_files_only": True} if offline is not None else {}
    if offline is not None and not _in_cache(source):
        raise _missing_weights_error(name, source, f"no such folder; {offline} and {source!r} is not in the "
                                                   f"Hugging Face cache")
    tf = require_transformers()
    config_cls, model_cls = getattr(tf, fam.config_class), getattr(tf, fam.model_class)
    try:  # the raw config.json first: from_pretrained would silently convert another model_type
        raw, _ = config_cls.get_config_dict(location, **local)
    except (OSError, ValueError) as err:
        if path.is_dir():
            raise ValueError(f"{where}: cannot read the transformers config ({err})") from err
        if offline is not None:
            raise _missing_weights_error(name, source, f"no such folder; {offline} and {source!r} is not in "
                                                       f"the Hugging Face cache") from None
        raise _missing_weights_error(name, source, f"no such folder, and the hub id could not be resolved: "
                                                   f"{type(err).__name__}: {str(err).splitlines()[0]}") from err
    _check_hf_config(name, raw, where)
    try:
        hf_model, info = model_cls.from_pretrained(location, dtype=torch.float32, output_loading_info=True,
                                                   **local)
    except (OSError, ValueError, RuntimeError) as err:
        raise ValueError(f"{where}: cannot load {fam.model_class} weights ({str(err).splitlines()[0]})") from err
    missing = sorted(info.get("missing_keys") or [])
    mismatched = info.get("mismatched_keys") or []
    if missing or mismatched:
        raise ValueError(f"{where}: the weights do not fit the config: missing {missing[:5]}, "
                         f"mismatched {[m[0] if isinstance(m, tuple) else m for m in list(mismatched)[:5]]}")
    return hf_model, _read_processor_config(path if path.is_dir() else None, source, offline is not None), source


def _in_cache(repo_id: str) -> bool:
    """Whether the Hugging Face cache holds ``repo_id``'s ``config.json`` (asks no server)."""
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return False
    return isinstance(try_to_load_from_cache(repo_id, "config.json"), str)


def _read_processor_config(path: Path | None, source: str, cache_only: bool = False) -> dict[str, Any] | None:
    """The folder's (or the cached hub repo's) ``preprocessor_config.json``, or None when there is none."""
    if path is not None:
        file = path / PREPROCESSOR_NAME
        if not file.is_file():
            return None
    else:
        try:
            from huggingface_hub import hf_hub_download

            file = Path(hf_hub_download(source, PREPROCESSOR_NAME, local_files_only=cache_only))
        except Exception:  # offline / not in the repo: the variant's documented defaults apply
            return None
    return read_json_object(file)


def _check_hf_config(name: str, cfg: dict[str, Any], where: str) -> None:
    """The config must be of the variant's family and, for Depth Anything, of its head type."""
    v = VARIANTS[name]
    model_type = cfg.get("model_type", v.family)
    if model_type != v.family:
        raise ValueError(f"{where}: a {model_type!r} configuration cannot build {name!r} "
                         f"(needs model_type {v.family!r})")
    if v.family == "depth_anything":
        kind = cfg.get("depth_estimation_type", "relative")
        want = "metric" if v.output_kind == "metric" else "relative"
        if kind != want:
            other = [n for n, o in VARIANTS.items() if o.family == v.family and o.output_kind != v.output_kind]
            raise ValueError(f"{where}: depth_estimation_type={kind!r} but {name!r} is a {want} model; "
                             f"use one of {other[:3]}…")


def build_hf(name: str, hf_config: dict[str, Any], where: str) -> nn.Module:
    tf = require_transformers()
    if not isinstance(hf_config, dict):
        raise TypeError(f"{where}: hf_config must be a dict (a transformers config), got {type(hf_config).__name__}")
    _check_hf_config(name, hf_config, where)
    fam = FAMILIES[VARIANTS[name].family]
    try:
        cfg = getattr(tf, fam.config_class).from_dict(copy.deepcopy(hf_config))
    except (TypeError, ValueError) as err:  # transformers' strict config validation
        raise ValueError(f"{where}: not a valid {fam.config_class} ({err})") from err
    return getattr(tf, fam.model_class)(cfg).float()
