"""Saving and loading the front-end's networks: ``config.json`` + ``model.safetensors`` (+ ``model.onnx``,
the deploy artifact run by ONNX Runtime on the per-frame path, and ``training.json``)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from ..utils import atomic_path, write_json_atomic
from .nets import LEGACY_LABELS, AssessorConfig, AssessorNet, RestorerConfig, RestorerNet, net_config_json
from .registry import labels

ASSETS = Path(__file__).resolve().parent.parent / "assets" / "models"
#: the shipped models
DEFAULT_ASSESSOR = ASSETS / "perception_assessor"
DEFAULT_RESTORER = ASSETS / "perception_restorer"

_ARCHS = {"assessor": (AssessorNet, AssessorConfig), "restorer": (RestorerNet, RestorerConfig)}


def save_net(net: torch.nn.Module, directory: str | os.PathLike, arch: str, extra: dict[str, Any] | None = None,
             onnx_size: tuple[int, int] = (192, 256)) -> Path:
    """Write ``config.json``, ``model.safetensors`` and the ONNX export ``model.onnx`` (fixed batch 1,
    dynamic H, W), all atomically."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    n = net.config.num_classes if arch == "assessor" else net.config.cond_dim - 1
    names = list(labels())
    if len(names) != n:
        raise ValueError(f"{arch} has {n} label outputs but {len(names)} labels are registered ({names})")
    cfg = {"arch": arch, "config": net_config_json(net.config), "labels": names, **(extra or {})}
    write_json_atomic(directory / "config.json", cfg)
    state = {k: v.detach().contiguous().cpu() for k, v in net.state_dict().items()}
    with atomic_path(directory / "model.safetensors") as tmp:
        save_file(state, str(tmp))
    export_onnx(net, directory / "model.onnx", arch, onnx_size)
    return directory


def export_onnx(net: torch.nn.Module, path: Path, arch: str, size: tuple[int, int]) -> None:
    """Export with the TorchScript exporter (opset 17), H and W dynamic."""
    net = net.eval()
    x = torch.rand(1, 3, *size)
    with warnings.catch_warnings(), atomic_path(path) as tmp:
        warnings.simplefilter("ignore")
        if arch == "assessor":
            torch.onnx.export(net, (x,), str(tmp), dynamo=False, input_names=["image"],
                              output_names=["logits", "severity"], opset_version=17,
                              dynamic_axes={"image": {2: "H", 3: "W"}})
        else:
            c = torch.zeros(1, net.config.cond_dim)
            torch.onnx.export(net, (x, c), str(tmp), dynamo=False, input_names=["image", "cond"],
                              output_names=["restored"], opset_version=17,
                              dynamic_axes={"image": {2: "H", 3: "W"}, "restored": {2: "H", 3: "W"}})


def load_net(directory: str | os.PathLike) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Load a saved network (eval mode) and its ``config.json``."""
    directory = Path(directory)
    cfg_path = directory / "config.json"
    if not cfg_path.is_file():
        raise FileNotFoundError(f"{cfg_path}: not found (a perception model folder has config.json + "
                                f"model.safetensors)")
    cfg = json.loads(cfg_path.read_text())
    arch = cfg.get("arch")
    if arch not in _ARCHS:
        raise ValueError(f"{cfg_path}: arch must be one of {list(_ARCHS)}, got {arch!r}")
    net_cls, conf_cls = _ARCHS[arch]
    conf = {k: tuple(v) if isinstance(v, list) else v for k, v in cfg["config"].items()}
    net = net_cls(conf_cls(**conf))
    net.load_state_dict(load_file(str(directory / "model.safetensors")))
    cfg["labels"] = net_labels(cfg, net, cfg_path)
    return net.eval(), cfg


def net_labels(cfg: dict[str, Any], net: torch.nn.Module, cfg_path: Path) -> list[str]:
    """The labels a saved network's outputs stand for: its ``config.json``'s ``"labels"`` (``LEGACY_LABELS``
    when it has none), as many as the network has label outputs, each a registered label."""
    names = cfg.get("labels", list(LEGACY_LABELS))
    n = net.config.num_classes if cfg["arch"] == "assessor" else net.config.cond_dim - 1
    if not isinstance(names, list) or len(names) != n or names[:1] != ["clean"]:
        raise ValueError(f"{cfg_path}: 'labels' must list the network's {n} labels, 'clean' first, got {names!r}")
    unknown = [k for k in names if k not in labels()]
    if unknown:
        raise ValueError(f"{cfg_path}: 'labels' names unregistered degradations {unknown}")
    return names


class OnnxSession:
    """An ONNX Runtime session for a perception network (CPU, ``threads`` intra-op threads, sequential)."""

    def __init__(self, path: str | os.PathLike, threads: int = 1) -> None:
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: ONNX file not found")
        self.session = ort.InferenceSession(str(self.path), so, providers=["CPUExecutionProvider"])
        self.input_names = [i.name for i in self.session.get_inputs()]

    def run(self, *arrays: np.ndarray) -> list[np.ndarray]:
        feeds = {n: np.ascontiguousarray(a, dtype=np.float32) for n, a in zip(self.input_names, arrays)}
        return self.session.run(None, feeds)
