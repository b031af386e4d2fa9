"""The predict contract: an RGB image of any size and an optional camera in, metric depth at the image's size out.

One function, :func:`predict_depth`, is the way every caller asks for depth — ``DepthModel.predict``, the
deploy runtimes' ``predict``, the router, ``engine.infer_images`` (eval, predict, the temporal filter), the
service and its stream, the agents' tools and SLAM's depth source all go through it — so the camera reaches the
model on every path and the input resize exists once.

A *model* here is anything with ``input_size = (H, W)`` that maps RGB ``[B,3,h,w]`` in [0, 1] to depth
``[B,1,h',w']`` when called: a ``DepthModel``, a deploy ``Runtime``, a ``Router``. For each image

1. the image is resized bilinearly (``align_corners=False``) to the model's ``input_size`` — unless the caller
   asks for ``resize=False`` (a fully convolutional model run at the image's own size; foundation experts'
   ``predict`` does, since they resize as their own processor does);
2. a model that uses the focal length (:func:`uses_focal`: a canonical-camera model, ``canonical_focal`` set,
   or one that declares ``uses_focal = True``, such as a router over canonical experts) is called as
   ``model(x, focal)`` with the camera's focal length *at the network input*,
   ``f_in = f_x · w_in / W`` (a resize of the width by ``w_in / W`` scales the focal the same way; the
   horizontal focal is the convention of :mod:`rtdepth.models.canonical`); every other model is called as
   ``model(x)`` — a fixed-camera model ignores the camera;
3. the prediction is resized back to ``H×W`` with :func:`rtdepth.models.resize_depth`.

No camera means the assumed camera (:func:`rtdepth.data.camera.assumed_camera`, 60° horizontal field of view):
callers report it with their result (headers, ``predictions.json``, the stream's messages).
``tta="flip"`` averages the prediction with the mirrored prediction of the mirrored image,
``d = ½ (f(x) + flip(f(flip(x))))`` (a mirrored camera has the same focal length).
"""

from __future__ import annotations

from typing import Any, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from ..data.camera import Camera, assumed_camera

__all__ = ["TTA_MODES", "check_tta", "model_device", "native_size", "predict_batch", "predict_depth", "resize_depth",
           "uses_focal"]

TTA_MODES = (None, "none", "flip")


def resize_image(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """RGB ``[B,3,H,W]`` → ``[B,3,h,w]``, bilinear, antialiased when it shrinks: the network's input as the
    training pipeline makes it (:func:`rtdepth.engine.data.resize_sample`); the one input resize of predict."""
    h, w = size
    if tuple(image.shape[-2:]) == (h, w):
        return image
    return F.interpolate(image, size=(h, w), mode="bilinear", align_corners=False,
                         antialias=h < image.shape[-2] or w < image.shape[-1])


def resize_depth(depth: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize depth ``[B,1,h,w]`` to ``size = (H, W)`` bilinearly (align_corners=False).

    The one resize of predictions used by every command (predict, eval, the runtimes)."""
    if not isinstance(depth, torch.Tensor) or depth.ndim != 4:
        got = tuple(depth.shape) if isinstance(depth, torch.Tensor) else type(depth).__name__
        raise ValueError(f"resize_depth: depth must be a [B,C,h,w] tensor, got {got}")
    given = size
    try:
        ok = len(size) == 2 and all(int(v) == v and int(v) >= 1 for v in size)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"resize_depth: size (H, W) must be 2 integers >= 1, got {given!r}")
    size = (int(size[0]), int(size[1]))
    if tuple(depth.shape[-2:]) == size:
        return depth
    return F.interpolate(depth, size=size, mode="bilinear", align_corners=False)


def check_tta(tta: str | None) -> str | None:
    """``None`` (or ``"none"``) or ``"flip"``; anything else raises ``ValueError`` naming the choices."""
    if tta not in TTA_MODES:
        raise ValueError(f"tta must be 'none' or 'flip', got {tta!r}")
    return None if tta in (None, "none") else tta


def native_size(model: Any) -> tuple[int, int]:
    """The model's input size ``(H, W)``; ``ValueError`` when it declares none."""
    size = getattr(model, "input_size", None)
    if size is None or len(size) != 2:
        raise ValueError(f"{type(model).__name__}: model declares no input_size (H, W)")
    return int(size[0]), int(size[1])


def model_device(model: Any) -> torch.device:
    """The device of a module's parameters (CPU for parameter-less modules and non-module runtimes)."""
    if isinstance(model, nn.Module):
        for tensors in (model.parameters(), model.buffers()):
            t = next(tensors, None)
            if t is not None:
                return t.device
    return torch.device("cpu")


def uses_focal(model: Any) -> bool:
    """Whether ``model`` takes the focal length: a canonical-camera model, or one declaring ``uses_focal``."""
    return getattr(model, "canonical_focal", None) is not None or bool(getattr(model, "uses_focal", False))


def _images(images: torch.Tensor | Sequence[torch.Tensor]) -> list[torch.Tensor]:
    if isinstance(images, torch.Tensor):
        shape = tuple(images.shape)
        if images.ndim == 3:
            images = images[None]
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"image must be [B,3,H,W] or [3,H,W] RGB, got shape {shape}")
        return list(images.unbind(0))
    out = list(images)
    for i, img in enumerate(out):
        if not isinstance(img, torch.Tensor) or img.ndim != 3 or img.shape[0] != 3:
            got = tuple(img.shape) if isinstance(img, torch.Tensor) else type(img).__name__
            raise ValueError(f"image {i} of the batch must be a [3,H,W] tensor, got {got}")
    return out


def _cameras(camera: Camera | Sequence[Camera | None] | None, n: int) -> list[Camera]:
    if camera is None or isinstance(camera, Camera):
        return [camera or assumed_camera()] * n
    cams = list(camera)
    if len(cams) != n:
        raise ValueError(f"predict_depth: {len(cams)} camera(s) for {n} image(s)")
    for i, c in enumerate(cams):
        if c is not None and not isinstance(c, Camera):
            raise TypeError(f"camera {i} must be a rtdepth.data.camera.Camera or None, got {type(c).__name__}")
    return [c or assumed_camera() for c in cams]


def _call(model: Any, batch: torch.Tensor, focal: torch.Tensor | None) -> torch.Tensor:
    """``model(batch[, focal])`` in eval mode (restored after), as a float tensor ``[B,1,h,w]``."""
    training = isinstance(model, nn.Module) and model.training
    if training:  # switching modes walks every submodule: only when needed
        model.eval()
    try:
        pred = model(batch) if focal is None else model(batch, focal)
    finally:
        if training:
            model.train(True)
    pred = torch.as_tensor(pred).float()
    if pred.ndim != 4 or pred.shape[0] != batch.shape[0] or pred.shape[1] != 1:
        raise ValueError(f"model output must be [B,1,h,w] with B={batch.shape[0]}, got {tuple(pred.shape)}")
    return pred


def _run(model: Any, batch: torch.Tensor, focal: torch.Tensor | None, tta: str | None) -> torch.Tensor:
    pred = _call(model, batch, focal)
    if tta == "flip":
        pred = 0.5 * (pred + _call(model, batch.flip(-1).contiguous(), focal).flip(-1))
    return pred


@torch.no_grad()
def predict_depth(model: Any, images: torch.Tensor | Sequence[torch.Tensor],
                  camera: Camera | Sequence[Camera | None] | None = None, *, tta: str | None = None,
                  resize: bool = True) -> list[torch.Tensor]:
    """Metric depth ``[1,H,W]`` (float32, CPU) for each RGB image in [0, 1] (see the module docstring).

    ``images``: ``[B,3,H,W]``, ``[3,H,W]`` or a list of ``[3,H,W]`` of any sizes; ``camera``: one
    :class:`~rtdepth.data.camera.Camera` for all, one per image, or ``None`` (the assumed camera).
    Images that share an input size run as one batch.
    """
    tta = check_tta(tta)
    imgs = _images(images)
    if not imgs:
        return []
    cams = _cameras(camera, len(imgs))
    device = model_device(model)
    focal_on = uses_focal(model)
    own_size = not resize
    size = None if own_size else native_size(model)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, img in enumerate(imgs):
        groups.setdefault(tuple(img.shape[-2:]) if own_size else size, []).append(i)  # type: ignore[arg-type]
    out: list[torch.Tensor | None] = [None] * len(imgs)
    for (h, w), rows in groups.items():
        xs = []
        for i in rows:
            x = imgs[i][None].to(device=device, dtype=torch.float32)
            if tuple(x.shape[-2:]) != (h, w):
                x = resize_image(x, (h, w))
            xs.append(x)
        focal = None
        if focal_on:
            focal = torch.tensor([cams[i].focal(imgs[i].shape[-1]) * w / imgs[i].shape[-1] for i in rows],
                                 dtype=torch.float32, device=device)
        pred = _run(model, xs[0] if len(xs) == 1 else torch.cat(xs), focal, tta)  # no copy for one image
        for k, i in enumerate(rows):
            out[i] = resize_depth(pred[k:k + 1], tuple(imgs[i].shape[-2:]))[0].cpu()
    return out  # type: ignore[return-value]


def predict_batch(model: Any, image: torch.Tensor, camera: Camera | Sequence[Camera | None] | None = None, *,
                  tta: str | None = None, resize: bool = True) -> torch.Tensor:
    """:func:`predict_depth` for a batch ``[B,3,H,W]`` (or ``[3,H,W]``) → ``[B,1,H,W]`` on the image's device."""
    if not isinstance(image, torch.Tensor):
        raise TypeError(f"image must be a torch.Tensor, got {type(image).__name__}")
    depth = predict_depth(model, image, camera, tta=tta, resize=resize)
    return torch.stack(depth).to(image.device)
