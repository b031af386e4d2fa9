"""Depth experts of a router: references (an asset name or a path) resolved to ready-to-run models.

A reference is a string: a path to anything :func:`rtdepth.engine.load_any` opens (a model folder, a run
folder, an ``.onnx`` file or a deploy artifact), or the name of a model shipped in ``rtdepth/assets/models/``
(``speed_synth_indoor``), so that a router folder that names only shipped experts works from a fresh install.
Relative paths are tried against the router folder first (``base``), then the working directory.

Output kinds: a ``metric`` expert's depth is used as is (the policy's scale multiplies it); a
``relative_inverse`` expert (affine-invariant inverse depth, e.g. Depth Anything V2 relative) is turned into a
depth up to scale by ``d = 1 / max(v, 1e-6 · max v)``, its scale coming from the policy — the unknown shift
of the inverse depth is not modelled (a limitation of ``routed = scale · expert``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ..engine.inference import load_any, native_size
from ..models.assets import shipped_models, shipped_path
from ..models.predict import resize_image, uses_focal

def asset_path(name: str) -> Path | None:
    """The folder of the shipped model ``name`` under ``rtdepth/assets/models/``, or ``None``."""
    return shipped_path(name)


def list_assets() -> list[str]:
    return shipped_models(None)


def resolve_ref(ref: str | os.PathLike, base: Path | None = None) -> Path:
    """The path an expert reference points to (see the module docstring); ``FileNotFoundError`` naming it."""
    text = os.fspath(ref)
    p = Path(text)
    candidates = [p] if p.is_absolute() else ([base / p] if base is not None else []) + [p]
    for c in candidates:
        if c.exists():
            return c
    a = asset_path(text)
    if a is not None:
        return a
    raise FileNotFoundError(f"expert {text!r}: neither a path ({', '.join(str(c) for c in candidates)}) nor a "
                            f"shipped model (assets: {', '.join(list_assets()) or 'none'})")


#: what ``load_router(..., backend=...)`` runs each expert on (None: as loaded, PyTorch eager for model folders)
EXPERT_BACKENDS = (None, "auto", "torch", "onnxruntime", "openvino")


def expert_runtime(model: Any, backend: str | None, threads: int | None = None, precision: str | None = None) -> Any:
    """``model`` on a deploy runtime: ``onnxruntime`` (exported once, verified, intra-op threads not spinning),
    ``openvino``/``torch``, or ``auto`` (:func:`rtdepth.deploy.auto.select_runtime`: the fastest installed within
    1 % of the model's own depth), at ``precision`` (None: fp32; a backend refuses what it cannot run); ``None``
    or a model that is already a runtime: unchanged."""
    if backend not in EXPERT_BACKENDS:
        raise ValueError(f"backend must be one of {[b for b in EXPERT_BACKENDS if b]}, got {backend!r}")
    if backend is None or not isinstance(model, torch.nn.Module):
        return model
    from ..deploy import load_runtime
    from ..deploy.auto import select_runtime
    from ..deploy.backends.onnxruntime import NO_SPIN

    if backend == "onnxruntime":
        return load_runtime(model, backend="onnxruntime", threads=threads, precision=precision, session_config=NO_SPIN)
    return select_runtime(model, backend=backend, precision=precision, threads=threads, session_config=NO_SPIN)[0]


@dataclass
class Expert:
    """A named depth model with its native input size and output kind; ``backend``: the deploy runtime it is
    moved to on first use (:func:`expert_runtime`), so that only the experts a run picks are converted."""

    name: str
    ref: str
    model: Any
    backend: str | None = None
    threads: int | None = None

    @property
    def input_size(self) -> tuple[int, int]:
        return native_size(self.model)

    @property
    def output_kind(self) -> str:
        return str(getattr(self.model, "output_kind", "metric"))

    @property
    def min_depth(self) -> float:
        return float(getattr(self.model, "min_depth", 1e-3))

    @property
    def max_depth(self) -> float:
        return float(getattr(self.model, "max_depth", 80.0))

    @property
    def uses_focal(self) -> bool:
        """Whether the expert's metric scale depends on the focal length (a canonical-camera model)."""
        return uses_focal(self.model)

    @torch.no_grad()
    def __call__(self, image: torch.Tensor, focal: float | torch.Tensor | None = None) -> torch.Tensor:
        """Depth (up to the policy's scale) ``[B,1,h,w]`` of RGB ``[B,3,H,W]`` resized to the native size.

        ``focal``: fx in pixels of ``image`` (one value or one per frame); a canonical-camera expert gets it at
        its own input, ``f · w_in / W`` (the predict contract, :mod:`rtdepth.models.predict`)."""
        if self.backend is not None:
            self.model, self.backend = expert_runtime(self.model, self.backend, self.threads), None
        x = resize_image(image, self.input_size)
        if focal is not None and self.uses_focal:
            f = torch.as_tensor(focal, dtype=torch.float32, device=x.device).reshape(-1)
            out = self.model(x, f * (x.shape[-1] / image.shape[-1]))
        else:
            out = self.model(x)
        out = torch.as_tensor(out).float()
        if self.output_kind == "relative_inverse":
            floor = 1e-6 * out.flatten(1).amax(1).clamp_min(1e-12).view(-1, 1, 1, 1)
            out = 1.0 / torch.maximum(out, floor)
        return out


def load_expert(ref: str | os.PathLike, name: str | None = None, base: Path | None = None,
                backend: str | None = None, threads: int | None = None) -> Expert:
    """Open the expert ``ref``; its name defaults to the asset name or the folder/file stem; ``backend`` (see
    :func:`expert_runtime`) is applied on the expert's first use."""
    if backend not in EXPERT_BACKENDS:
        raise ValueError(f"backend must be one of {[b for b in EXPERT_BACKENDS if b]}, got {backend!r}")
    path = resolve_ref(ref, base)
    model = load_any(path)
    kind = str(getattr(model, "output_kind", "metric"))
    if kind not in ("metric", "relative_inverse"):
        raise ValueError(f"expert {os.fspath(ref)!r}: output kind {kind!r} is not supported (metric or "
                         f"relative_inverse)")
    stem = path.name if path.is_dir() else path.stem
    if path.is_dir() and stem == "model" and path.parent.name:  # a run folder's model/
        stem = path.parent.name
    return Expert(name=name or stem, ref=os.fspath(ref), model=model, backend=backend, threads=threads)
