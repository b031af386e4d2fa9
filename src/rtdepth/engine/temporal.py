"""Temporally consistent depth for video: a streaming predictor with an exponential filter on aligned depth.

A per-frame network flickers: its depth for the same surface jumps from frame to frame. The filter keeps a
state ``f`` (the previous output) and, for each new prediction ``d_t``:

1. *motion compensation* — ``mode="flow"`` first warps ``f`` into the new frame with dense optical flow
   (OpenCV Farnebäck, from frame ``t`` to ``t-1``; ``f'(p) = f(p + flow(p))``); ``mode="ema"`` uses ``f`` as is;
2. *scale/shift alignment* — ``(s, b) = argmin Σ_p (s·f'(p) + b − d_t(p))²`` over pixels where both are valid
   (closed form, :func:`fit_scale_shift`), so a global change of depth from camera motion (moving forward
   shifts every depth) or from the network is absorbed by the state and the output keeps the scale of the
   current prediction (no drift);
3. *exponential filter* — ``f_t = α·d_t + (1 − α)·(s·f' + b)``, except where the aligned state disagrees with
   the prediction by more than ``reset`` (relative) or, with flow, where the warped previous image differs
   from the current one by more than ``photo`` (grey levels / 255): there (disocclusions, moving objects)
   ``f_t = d_t``.

``mode="off"`` returns the predictions unchanged. :class:`StreamPredictor` runs a model frame by frame with
a filter (the WebSocket of ``rtdepth serve`` and :func:`iter_video_depth` use it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Iterator

import cv2
import numpy as np

from ..data.camera import Camera
from ..data.sample import image_tensor
from ..models.predict import predict_depth

TEMPORAL_MODES = ("off", "ema", "flow")


def fit_scale_shift(src: np.ndarray, dst: np.ndarray, mask: np.ndarray | None = None) -> tuple[float, float]:
    """Least-squares ``(s, b)`` minimising ``Σ (s·src + b − dst)²`` over ``mask`` (default: both > 0).

    Closed form: ``s = cov(src, dst) / var(src)``, ``b = mean(dst) − s·mean(src)``; ``(1, 0)`` when fewer than
    two pixels are valid or ``src`` is constant.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape:
        raise ValueError(f"src and dst must have the same shape, got {src.shape} and {dst.shape}")
    m = (np.isfinite(src) & np.isfinite(dst) & (src > 0) & (dst > 0)) if mask is None else np.asarray(mask, bool)
    if m.sum() < 2:
        return 1.0, 0.0
    x, y = src[m], dst[m]
    xm, ym = x.mean(), y.mean()
    var = ((x - xm) ** 2).mean()
    if var <= 1e-12:
        return 1.0, float(ym - xm)
    s = float(((x - xm) * (y - ym)).mean() / var)
    return s, float(ym - s * xm)


def warp_by_flow(img: np.ndarray, flow: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """Backward warp ``out(p) = img(p + flow(p))`` (flow ``[H,W,2]`` in pixels, x then y); outside → 0."""
    H, W = img.shape[:2]
    if flow.shape != (H, W, 2):
        raise ValueError(f"flow must be [H,W,2] = {(H, W, 2)}, got {flow.shape}")
    gx, gy = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    return cv2.remap(img.astype(np.float32), gx + flow[..., 0], gy + flow[..., 1], interpolation,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _gray(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2GRAY)


@dataclass
class TemporalFilter:
    """Stateful filter of a depth stream (see the module docstring for the three steps)."""

    mode: str = "ema"
    alpha: float = 0.3
    reset: float = 0.15
    photo: float = 0.1

    def __post_init__(self) -> None:
        if self.mode not in TEMPORAL_MODES:
            raise ValueError(f"temporal mode must be one of {TEMPORAL_MODES}, got {self.mode!r}")
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha (weight of the new frame) must lie in (0, 1], got {self.alpha}")
        if not self.reset > 0 or not self.photo > 0:
            raise ValueError(f"reset and photo thresholds must be positive, got {self.reset}, {self.photo}")
        self._state: np.ndarray | None = None
        self._gray: np.ndarray | None = None
        self.last: dict[str, float] = {}

    def clear(self) -> None:
        """Forget the state (a new video or a cut)."""
        self._state, self._gray, self.last = None, None, {}

    def __call__(self, depth: np.ndarray, rgb: np.ndarray | None = None) -> np.ndarray:
        """Filtered depth ``[H,W]`` float32 for the prediction ``depth`` of the frame ``rgb`` (uint8 [H,W,3])."""
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim != 2:
            raise ValueError(f"depth must be [H,W], got shape {depth.shape}")
        if self.mode == "flow" and (rgb is None or rgb.shape[:2] != depth.shape):
            raise ValueError(f"mode 'flow' needs the frame's RGB image of size {depth.shape}, got "
                             f"{None if rgb is None else rgb.shape}")
        if self.mode == "off":
            return depth
        gray = _gray(rgb) if rgb is not None and self.mode == "flow" else None
        prev = self._state
        if prev is None or prev.shape != depth.shape:
            out = depth.copy()
            self.last = {"scale": 1.0, "shift": 0.0, "reset_fraction": 1.0}
        else:
            keep = np.ones(depth.shape, dtype=bool)
            if self.mode == "flow":
                flow = cv2.calcOpticalFlowFarneback(gray, self._gray, None, pyr_scale=0.5, levels=3, winsize=15,
                                                    iterations=3, poly_n=5, poly_sigma=1.2, flags=0)
                prev = warp_by_flow(prev, flow)
                seen = warp_by_flow(self._gray.astype(np.float32), flow)
                keep &= np.abs(seen - gray.astype(np.float32)) <= 255.0 * self.photo
            valid = (prev > 0) & (depth > 0) & np.isfinite(prev) & np.isfinite(depth)
            s, b = fit_scale_shift(prev, depth, valid & keep)
            aligned = s * prev + b
            with np.errstate(divide="ignore", invalid="ignore"):
                agree = np.abs(aligned - depth) <= self.reset * depth
            keep &= valid & agree & (aligned > 0)
            out = np.where(keep, self.alpha * depth + (1.0 - self.alpha) * aligned, depth).astype(np.float32)
            self.last = {"scale": s, "shift": b, "reset_fraction": float(1.0 - keep.mean())}
        self._state, self._gray = out, gray
        return out


class StreamPredictor:
    """Depth of a stream of frames with a model and a :class:`TemporalFilter` (one per stream)."""

    def __init__(self, model: Any, temporal: str | TemporalFilter = "ema", camera: Camera | None = None,
                 **filter_options: float):
        self.model = model
        #: the frames' camera (None: the assumed camera), handed to the model by the predict contract
        self.camera = camera
        self.filter = temporal if isinstance(temporal, TemporalFilter) else TemporalFilter(temporal, **filter_options)

    def raw(self, rgb: np.ndarray) -> np.ndarray:
        """The model's depth ``[H,W]`` (metres, at the frame's size) for a uint8 RGB frame, unfiltered."""
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"frame must be uint8 [H,W,3] RGB, got {rgb.dtype} {rgb.shape}")
        image = image_tensor(rgb)
        return predict_depth(self.model, [image], self.camera)[0][0].numpy()

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """Filtered depth of the next frame."""
        return self.filter(self.raw(rgb), rgb)


def iter_video_depth(model: Any, path: str | os.PathLike, temporal: str = "ema", camera: Camera | None = None,
                     **filter_options: float) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Yield ``(index, rgb, depth)`` for every frame of a video file, filtered with ``temporal`` (``camera``: the
    video's intrinsics, None: the assumed camera)."""
    cap = cv2.VideoCapture(os.fspath(path))
    if not cap.isOpened():
        raise ValueError(f"{path}: cannot open video")
    stream = StreamPredictor(model, temporal, camera, **filter_options)
    index = 0
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            yield index, rgb, stream(rgb)
            index += 1
    finally:
        cap.release()
    if index == 0:
        raise ValueError(f"{path}: no frame could be decoded")
