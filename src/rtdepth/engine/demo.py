"""The main job on embedded data: render a fresh synthetic test set, predict, evaluate, draw.

``run_demo`` renders a small synthetic test set from seeds never used in training, evaluates the shipped
SPEED model (``rtdepth/assets/models/``) beside a constant-depth baseline, and writes one picture per sample
(RGB | ground truth | prediction | error) and ``metrics.json``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..utils import write_json_atomic
from .baseline import ConstantDepth

ASSETS = Path(__file__).resolve().parents[1] / "assets" / "models"
SHIPPED_MODELS = {"indoor": "speed_synth_indoor", "outdoor": "speed_synth_outdoor"}  # best on synthetic test scenes (docs/REAL.md)
DEMO_SEED = 90_000  # training data use seeds < 1000


def shipped_model_path(scene: str = "indoor") -> Path | None:
    """The folder of the model shipped for ``scene``, or None when this checkout has none."""
    path = ASSETS / SHIPPED_MODELS[scene]
    return path if (path / "config.json").is_file() else None


def _baseline_value(model_path: Path | None, meta: dict[str, Any]) -> tuple[float, str]:
    """The baseline's constant: the training set's median depth when the shipped model recorded it."""
    if model_path is not None and (model_path / "training.json").is_file():
        info = json.loads((model_path / "training.json").read_text())
        if "train_median_depth" in info:
            return float(info["train_median_depth"]), "median depth of the training set"
    lo, hi = float(meta.get("min_depth", 0.1)), float(meta.get("max_depth", 10.0))
    return math.sqrt(lo * hi), "geometric mean of the depth range"


def run_demo(out: str | os.PathLike, model: str | os.PathLike | None = None, scene: str = "indoor",
             sequences: int = 2, frames: int = 4, size: tuple[int, int] = (192, 256), seed: int = DEMO_SEED,
             progress: bool = True) -> dict[str, Any]:
    """Run the demo into ``out``; returns ``{"baseline": metrics, "model": metrics | None, ...}``."""
    from ..data import load_dataset
    from ..data.synthetic import render_dataset
    from .evaluate import evaluate
    from .inference import infer_images, load_any
    from .visualize import comparison_panel
    from ..data.io import write_rgb

    out = Path(out)
    data_root = render_dataset(out / "data", scene=scene, sequences=sequences, frames=frames, size=size,
                               seed=seed, split="test", progress=progress)
    dataset = load_dataset("folder", str(data_root), split="test")
    model_path = Path(model) if model is not None else shipped_model_path(scene)
    net = load_any(model_path) if model_path is not None else None
    value, value_source = _baseline_value(model_path, dataset[0]["meta"])
    baseline = ConstantDepth(value, input_size=size)

    result: dict[str, Any] = {"scene": scene, "seed": seed, "samples": len(dataset),
                              "data": str(data_root), "protocol": "none",
                              "baseline": {"name": baseline.model_name, "value_source": value_source}}
    result["baseline"]["metrics"] = evaluate(baseline, dataset, structure=True, progress=progress,
                                             description="baseline")
    if net is not None:
        result["model"] = {"name": getattr(net, "model_name", type(net).__name__), "path": str(model_path)}
        result["model"]["metrics"] = evaluate(net, dataset, structure=True, progress=progress,
                                              description=result["model"]["name"])
        pictures = out / "pictures"
        for i in range(len(dataset)):
            sample = dataset[i]
            pred = infer_images(net, [sample["image"]])[0][0].numpy()
            rgb = np.round(sample["image"].numpy().transpose(1, 2, 0) * 255).astype(np.uint8)
            panel = comparison_panel(rgb, sample["depth"][0].numpy(), pred, title=sample["meta"]["name"])
            write_rgb(pictures / f"{sample['meta']['name']}.png", panel)
        result["pictures"] = str(pictures)
    else:
        result["model"] = None
    write_json_atomic(out / "metrics.json", result)
    return result
