"""Loading a model from anything a user may pass, and batched inference at native size.

:func:`load_any` is the one model loader of ``eval``, ``predict`` and the search: a ``DepthModel``, a model
folder (``save_pretrained``), or a training run folder (its ``model/``). Other formats register a loader
by file suffix with :func:`register_loader` (the deploy layer adds ``.onnx``), and other kinds of folder by a
marker file with :func:`register_folder_loader` (the route layer adds router folders, marked by
``router.json``), so that this layer need not import the layers below it.

A "model" here is anything with ``input_size = (H, W)`` that maps RGB ``[B,3,H,W]`` in [0, 1] to depth
``[B,1,h,w]`` when called; :func:`infer_images` resizes each image to the native size (bilinear,
align_corners=False, as ``DepthModel.predict``), runs one batch, and resizes each prediction back to its
image's size with :func:`rtdepth.models.resize_depth`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from ..models import load_model, resize_depth
from ..models.base import CONFIG_NAME

_LOADERS: dict[str, Callable[[Path], Any]] = {}
_FOLDER_LOADERS: dict[str, Callable[[Path], Any]] = {}


def register_loader(suffix: str, loader: Callable[[Path], Any]) -> None:
    """Let :func:`load_any` open files ending in ``suffix`` (e.g. ``".onnx"``) with ``loader(path)``."""
    if not suffix.startswith("."):
        raise ValueError(f"suffix must start with '.', got {suffix!r}")
    _LOADERS[suffix.lower()] = loader


def register_folder_loader(marker: str, loader: Callable[[Path], Any]) -> None:
    """Let :func:`load_any` open folders holding the file ``marker`` (e.g. ``"router.json"``), or run folders
    holding ``model/marker``, with ``loader(folder)``."""
    if not marker or "/" in marker or "\\" in marker:
        raise ValueError(f"marker must be a plain file name, got {marker!r}")
    _FOLDER_LOADERS[marker] = loader


def load_any(model_or_path: Any, device: str | torch.device | None = None) -> Any:
    """Return a ready-to-run model (in eval mode) from a model object, a model folder or a run folder."""
    if isinstance(model_or_path, nn.Module):
        model = model_or_path
    elif callable(model_or_path) and hasattr(model_or_path, "input_size"):
        return model_or_path  # an already-built runtime (e.g. an ONNX session wrapper)
    else:
        path = Path(os.fspath(model_or_path))
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such model folder or file")
        if path.is_dir():
            for marker, folder_loader in _FOLDER_LOADERS.items():
                for folder in (path, path / "model"):
                    if (folder / marker).is_file():
                        return folder_loader(folder)
            if (path / "artifact.json").is_file() and ".json" in _LOADERS:  # a deploy artifact folder
                return _LOADERS[".json"](path / "artifact.json")
            if (path / CONFIG_NAME).is_file():
                model = load_model(path)
            elif (path / "model" / CONFIG_NAME).is_file():  # a training run folder
                model = load_model(path / "model")
            else:
                raise FileNotFoundError(f"{path}: neither a model folder ({CONFIG_NAME} + weights) nor a run "
                                        f"folder with model/{CONFIG_NAME}")
        else:
            loader = _LOADERS.get(path.suffix.lower())
            if loader is None:
                known = ", ".join(sorted(_LOADERS)) or "none registered"
                raise ValueError(f"{path}: cannot load a model from a {path.suffix or 'suffix-less'} file "
                                 f"(model folders are supported; file formats: {known})")
            return loader(path)
    if device is not None:
        model = model.to(device)
    model.eval()
    return model


def model_device(model: Any) -> torch.device:
    """The device of a module's parameters (CPU for parameter-less modules and non-module runtimes)."""
    if isinstance(model, nn.Module):
        p = next(model.parameters(), None)
        if p is not None:
            return p.device
        b = next(model.buffers(), None)
        if b is not None:
            return b.device
    return torch.device("cpu")


def native_size(model: Any) -> tuple[int, int]:
    size = getattr(model, "input_size", None)
    if size is None or len(size) != 2:
        raise ValueError(f"{type(model).__name__}: model declares no input_size (H, W)")
    return int(size[0]), int(size[1])


def canonical_focal(model: Any) -> float | None:
    """The model's canonical-camera focal length (:mod:`rtdepth.models.canonical`), or None."""
    value = getattr(model, "canonical_focal", None)
    return None if value is None else float(value)


TTA_MODES = (None, "none", "flip")


def check_tta(tta: str | None) -> str | None:
    """``None`` (or ``"none"``) or ``"flip"``; anything else raises ``ValueError`` naming the choices."""
    if tta not in TTA_MODES:
        raise ValueError(f"tta must be 'none' or 'flip', got {tta!r}")
    return None if tta in (None, "none") else tta


def _run(model: Any, batch: torch.Tensor, focal: torch.Tensor | None) -> torch.Tensor:
    if isinstance(model, nn.Module) and model.training:  # switching modes walks every submodule: only if needed
        model.eval()
        try:
            pred = model(batch) if focal is None else model(batch, focal)
        finally:
            model.train(True)
    else:
        pred = model(batch) if focal is None else model(batch, focal)
    return torch.as_tensor(pred).float()


@torch.no_grad()
def infer_images(model: Any, images: Sequence[torch.Tensor], fx: Sequence[float | None] | None = None,
                 tta: str | None = None) -> list[torch.Tensor]:
    """Depth ``[1,H,W]`` (float32, CPU) for each RGB ``[3,H,W]`` image in [0, 1], in one batch at native size.

    ``fx``: each image's focal length in its own pixels; a model with ``canonical_focal`` gets the focal
    length at its input (``fx · w / W``), an image without one (None) the canonical camera's.
    ``tta="flip"``: horizontal-flip test-time augmentation (as Monodepth2's and BTS's post-processing, without
    the edge ramp), ``d = ½ (f(x) + flip(f(flip(x))))`` at the network's output; a mirrored camera has the same
    focal length, and ``cx`` is not a network input. The result is exactly mirror-equivariant:
    ``tta(flip(x)) = flip(tta(x))``. Costs two forward passes."""
    tta = check_tta(tta)
    if len(images) == 0:
        return []
    if fx is not None and len(fx) != len(images):
        raise ValueError(f"infer_images: {len(fx)} focal length(s) for {len(images)} image(s)")
    size = native_size(model)
    f_c = canonical_focal(model)
    focal = None
    if f_c is not None and fx is not None and any(f is not None for f in fx):
        focal = torch.tensor([f_c if f is None else float(f) * size[1] / img.shape[-1] for f, img in zip(fx, images)])
    device = model_device(model)
    xs = []
    for i, img in enumerate(images):
        if not isinstance(img, torch.Tensor) or img.ndim != 3 or img.shape[0] != 3:
            raise ValueError(f"image {i} of the batch must be a [3,H,W] tensor, got "
                             f"{tuple(img.shape) if isinstance(img, torch.Tensor) else type(img).__name__}")
        x = img[None].to(device=device, dtype=torch.float32)
        if tuple(x.shape[-2:]) != size:
            x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
        xs.append(x)
    batch = torch.cat(xs)
    if focal is not None:
        focal = focal.to(device)
    pred = _run(model, batch, focal)
    if pred.ndim != 4 or pred.shape[0] != len(images) or pred.shape[1] != 1:
        raise ValueError(f"model output must be [B,1,h,w] with B={len(images)}, got {tuple(pred.shape)}")
    if tta == "flip":
        mirrored = _run(model, batch.flip(-1).contiguous(), focal).flip(-1)
        pred = 0.5 * (pred + mirrored)
    return [resize_depth(pred[i:i + 1], tuple(img.shape[-2:]))[0].cpu() for i, img in enumerate(images)]


def model_identity(model: Any) -> str | None:
    """A string that changes whenever ``model`` would predict differently, or ``None`` when unknown.

    - an object with an ``identity`` attribute or method (a runtime may declare one): that string;
    - a ``torch.nn.Module``: a BLAKE2b digest of its class, registered name and config, and every
      parameter and buffer (name, dtype, shape, bytes) — exact for any module, built or loaded;
    - a runtime wrapping a module in ``.model`` (``TorchRuntime``): its class, ``name`` (the mode) and
      ``precision`` plus the module's identity;
    - a runtime with ``files()`` (ONNX, OpenVINO): its class, ``name``, ``precision``, ``input_size`` and the
      path, size and mtime (ns) of each file it loaded.
    """
    ident = getattr(model, "identity", None)
    if callable(ident):
        ident = ident()
    if isinstance(ident, str) and ident:
        return ident
    h = hashlib.blake2b(digest_size=16)
    if isinstance(model, nn.Module):
        head = {"class": f"{type(model).__module__}.{type(model).__qualname__}",
                "name": getattr(model, "model_name", None), "config": getattr(model, "model_config", None),
                "input_size": list(native_size(model)) if getattr(model, "input_size", None) else None}
        h.update(json.dumps(head, sort_keys=True, default=str).encode())
        for key, t in model.state_dict().items():
            t = t.detach()
            h.update(f"{key}|{t.dtype}|{tuple(t.shape)}".encode())
            if t.is_quantized:
                t = t.int_repr()
            h.update(t.cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
        return f"torch:{h.hexdigest()}"
    inner = getattr(model, "model", None)
    if isinstance(inner, nn.Module):  # a runtime wrapping a PyTorch model (e.g. TorchRuntime in a mode)
        head = f"{type(model).__qualname__}|{getattr(model, 'name', None)}|{getattr(model, 'precision', None)}"
        return f"{type(model).__name__}:{head}:{model_identity(inner)}"
    files = getattr(model, "files", None)
    if callable(files):
        paths = [Path(p) for p in files()]
        if not paths:
            return None
        head = {"class": type(model).__qualname__, "name": getattr(model, "name", None),
                "precision": getattr(model, "precision", None), "input_size": list(native_size(model))}
        h.update(json.dumps(head, sort_keys=True, default=str).encode())
        for p in paths:
            st = p.stat()
            h.update(f"{p.resolve()}|{st.st_size}|{st.st_mtime_ns}".encode())
        return f"{type(model).__name__}:{h.hexdigest()}"
    return None
