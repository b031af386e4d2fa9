"""Loading a model from anything a user may pass, and batched inference at native size.

:func:`load_any` is the one model loader of ``eval``, ``predict``, ``serve``, ``slam`` and the search: a
``DepthModel``, a model folder (``save_pretrained``), a training run folder (its ``model/``) or a shipped model's
name. Other formats are declared as entry points of the group :data:`FORMAT_GROUP` in ``pyproject.toml`` (the
deploy layer's ``.onnx``/``.xml``/``.json`` files and ``artifact.json`` folders, the route layer's ``router.json``
folders) and loaded on first use, so that this layer need not import the layers below it and no caller imports a
layer for its side effect; :func:`register_loader` / :func:`register_folder_loader` add one at run time.

A "model" here is anything with ``input_size = (H, W)`` that maps RGB ``[B,3,H,W]`` in [0, 1] to depth
``[B,1,h,w]`` when called; :func:`infer_images` is the predict contract of
:func:`rtdepth.models.predict.predict_depth` for a list of images (the camera reaches the model there).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Sequence

import torch
from torch import nn

from ..data.camera import Camera, make_camera
from ..models import load_model
from ..models.assets import resolve_model_path
from ..models.base import CONFIG_NAME
from ..models.predict import TTA_MODES, check_tta, model_device, native_size, predict_depth  # noqa: F401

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


#: the entry-point group through which packages declare model formats (``pyproject.toml``): an entry named
#: ``.SUFFIX`` opens files, any other name is a marker file that identifies a folder; the value is a loader
#: ``path -> model``. rtdepth's own lower layers declare theirs there (ONNX / OpenVINO files and artifact folders
#: from ``rtdepth.deploy``, router folders from ``rtdepth.route``), so no command imports a layer for its side
#: effect, and a plug-in package can add a format without touching rtdepth.
FORMAT_GROUP = "rtdepth.model_formats"
_PLUGINS_READ = False


def _read_plugins() -> None:
    """Register the loaders declared in the :data:`FORMAT_GROUP` entry points, once (explicit registrations
    made before keep precedence)."""
    global _PLUGINS_READ
    if _PLUGINS_READ:
        return
    _PLUGINS_READ = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=FORMAT_GROUP):
        def loader(path: Path, _ep: Any = ep) -> Any:
            return _ep.load()(path)

        table = _LOADERS if ep.name.startswith(".") else _FOLDER_LOADERS
        table.setdefault(ep.name.lower() if ep.name.startswith(".") else ep.name, loader)


def load_any(model_or_path: Any, device: str | torch.device | None = None) -> Any:
    """Return a ready-to-run model (in eval mode) from a model object, a model folder, a run folder, a file a
    registered loader opens, or the name of a shipped model (from any working directory)."""
    if isinstance(model_or_path, nn.Module):
        model = model_or_path
    elif callable(model_or_path) and hasattr(model_or_path, "input_size"):
        return model_or_path  # an already-built runtime (e.g. an ONNX session wrapper)
    else:
        if not isinstance(model_or_path, (str, os.PathLike)):
            raise TypeError(f"load_any: expected a model, a runtime (input_size and a call), or a path or shipped "
                            f"model name, got {type(model_or_path).__name__}")
        path = resolve_model_path(model_or_path)  # a path, or a shipped model's name
        _read_plugins()
        if path.is_dir():
            for marker, folder_loader in _FOLDER_LOADERS.items():
                for folder in (path, path / "model"):
                    if (folder / marker).is_file():
                        return folder_loader(folder)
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


def infer_images(model: Any, images: Sequence[torch.Tensor], fx: Sequence[float | None] | None = None,
                 tta: str | None = None, cameras: Sequence[Camera | None] | Camera | None = None
                 ) -> list[torch.Tensor]:
    """Depth ``[1,H,W]`` (float32, CPU) for each RGB ``[3,H,W]`` image in [0, 1]: the predict contract,
    :func:`rtdepth.models.predict.predict_depth` (one batch at native size, each prediction resized back).

    ``cameras``: one :class:`~rtdepth.data.camera.Camera` for all or one per image (None: the assumed
    camera); ``fx`` instead: each image's focal length in its own pixels (None: the assumed camera's).
    ``tta="flip"``: horizontal-flip test-time augmentation (2 passes, exactly mirror-equivariant)."""
    if fx is not None:
        if cameras is not None:
            raise ValueError("infer_images: give cameras or fx, not both")
        if len(fx) != len(images):
            raise ValueError(f"infer_images: {len(fx)} focal length(s) for {len(images)} image(s)")
        cameras = [None if f is None else make_camera(fx=float(f)) for f in fx]
    return predict_depth(model, list(images), cameras, tta=tta)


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
