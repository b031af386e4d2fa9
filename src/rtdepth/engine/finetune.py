"""Starting a training run from a trained model (``model.init: PATH``) and the initial output depth.

``PATH`` is a model folder (``config.json`` + ``model.safetensors``), a run folder written by ``rtdepth train``
(its best weights, ``model/``; ``last/`` when there is no ``model/``), or the name of a model shipped in
``rtdepth/assets/models/`` (``model.init=speed_synth_indoor``). The run's model is the source's architecture:
``model.name`` defaults to the source's, ``model.options`` are the source's with the config's on top.
Fine-tuning keeps the output the source was trained for, so a different architecture (name, weights that do not fit) or a different output
range (``min_depth``, ``max_depth``, ``depth_map``) is an error that names both sides.

Without ``model.init``, the head's bias is set so that the untrained network outputs the training set's
median depth (``model.init_depth: data``), the range's median (``range``) or a given number of metres.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from torch.utils.data import Dataset

from ..models.assets import shipped_kind, shipped_models, shipped_path
from ..models.base import CONFIG_NAME, read_model_config

#: the options that define the model's output; fine-tuning must keep them
OUTPUT_OPTIONS = ("min_depth", "max_depth", "depth_map")


def resolve_init_path(path: str | Path) -> Path:
    """The model folder behind ``model.init``: ``path`` itself, or a run folder's ``model/`` (else ``last/``)."""
    p = Path(path)
    shipped = shipped_path(path) if not p.exists() else None
    if shipped is not None and shipped_kind(shipped) == "depth":
        return shipped  # a shipped depth model by name
    if (p / CONFIG_NAME).is_file():
        return p
    for sub in ("model", "last"):
        if (p / sub / CONFIG_NAME).is_file():
            return p / sub
    if not p.exists():
        raise FileNotFoundError(f"model.init: {p} does not exist (expected a model folder, a run folder or a "
                                f"shipped depth model: {', '.join(shipped_models('depth'))})")
    raise FileNotFoundError(f"model.init: {p} is neither a model folder ({CONFIG_NAME} + model.safetensors) nor a "
                            f"run folder (with model/ or last/)")


def init_model_spec(path: str | Path, name: str | None, options: dict[str, Any]) -> tuple[Path, str, dict[str, Any]]:
    """``(model folder, model name, options)`` of a run that starts from ``path``.

    ``name`` None takes the source's; ``options`` override the source's. Raises ``ValueError`` when the name
    or an output option (:data:`OUTPUT_OPTIONS`) differs from the source's."""
    folder = resolve_init_path(path)
    cfg = read_model_config(folder)
    src_name, src_options = str(cfg["rtdepth_model"]), dict(cfg.get("config", {}))
    if name is not None and name != src_name:
        raise ValueError(f"model.init: {folder} holds a {src_name!r} model, but model.name is {name!r} (fine-tuning "
                         f"keeps the architecture: set model.name={src_name} or leave it out)")
    merged = {**src_options, **options}
    for key in OUTPUT_OPTIONS:
        if key in options and key in src_options and _differs(options[key], src_options[key]):
            raise ValueError(f"model.init: {folder} was trained for {key}={src_options[key]!r}, the config asks for "
                             f"{key}={options[key]!r}; fine-tuning keeps the output range (drop "
                             f"model.options.{key}, or train from scratch without model.init)")
    return folder, src_name, merged


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return not math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=0.0)
    return a != b


def load_init_weights(model: Any, folder: Path) -> None:
    """Copy the weights of the model folder ``folder`` into ``model`` (same architecture and output range)."""
    from ..models import load_model

    source = load_model(folder)
    for key in OUTPUT_OPTIONS:
        mine, theirs = getattr(model, key), getattr(source, key)
        if _differs(mine, theirs):
            raise ValueError(f"model.init: {folder} outputs {key}={theirs!r}, the model to train {key}={mine!r}; "
                             f"fine-tuning keeps the output range (drop model.options.{key}, or train from scratch "
                             f"without model.init)")
    try:
        model.load_state_dict(source.state_dict(), strict=True)
    except RuntimeError as err:
        detail = " ".join(str(err).split("\n")[1:3]).strip()
        raise ValueError(f"model.init: the weights of {folder} ({source.model_name}, {source.model_config}) do not "
                         f"fit the model to train ({model.model_name}, {model.model_config}): {detail}") from err


def load_init_encoder(model: Any, spec: str, verbose: bool = False) -> dict[str, Any]:
    """``model.init_encoder``: copy the MobileNet encoder of the FastDepth ``spec`` (a shipped name, model or run
    folder) into ``model`` where the shapes allow; returns the report (``ValueError`` when nothing fits)."""
    from ..models import load_model
    from ..models.transfer import transfer_encoder

    report = transfer_encoder(load_model(resolve_init_path(spec)), model)
    if verbose:
        print("\n".join(report.lines()[:1] + [line for line in report.lines()[1:] if "loaded" in line]))
    return report.as_dict()


def median_depth(dataset: Dataset, max_samples: int = 64, indices: Sequence[int] | None = None) -> float:
    """Median of the valid ground-truth depths (``min_depth ≤ d ≤ max_depth`` of each sample, ``d > 0``) over
    up to ``max_samples`` evenly spaced samples of ``dataset``; ``ValueError`` when none is valid."""
    n = len(dataset)  # type: ignore[arg-type]
    if indices is None:
        indices = sorted(set(np.linspace(0, n - 1, min(n, max_samples)).round().astype(int).tolist())) if n else []
    values = []
    for i in indices:
        sample = dataset[i]
        d = np.asarray(sample["depth"], dtype=np.float32).reshape(-1)
        meta = sample.get("meta", {})
        lo, hi = float(meta.get("min_depth", 0.0)), float(meta.get("max_depth", math.inf))
        d = d[(d > 0) & (d >= lo) & (d <= hi)]
        if d.size:
            values.append(d[:: max(1, d.size // 4096)])  # a strided subset: the median of ~4k pixels per image
    if not values:
        raise ValueError("the training set has no valid depth pixel to take a median of")
    return float(np.median(np.concatenate(values)))
