"""One prediction in a worker thread (decode → assess/restore → route once → infer → statistics) and its headers.

Everything a request computes runs in one hop to the pool's thread (:func:`run_prediction`), so the event loop
only parses, admits and writes; the depth statistics (headers, JSON) are computed there once per request.
"""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
from fastapi import Request

from ..data.camera import Camera, make_camera
from ..data.sample import image_tensor
from ..engine.temporal import StreamPredictor
from ..models.predict import predict_depth
from ..utils import OptionError
from .config import ServeConfig
from .encode import depth_stats
from .errors import ServeError, bad_request
from .extras import Extras
from .images import decode_image
from .models import ServedModel
from .upload import read_upload

if TYPE_CHECKING:
    from .deps import ServiceState


@dataclass
class Prediction:
    """What one request computed: the (restored) image, depth at its size, timings, optional panels."""

    rgb: np.ndarray
    depth: np.ndarray
    decode_ms: float
    inference_ms: float
    quality: dict[str, Any] | None = None
    route: dict[str, Any] | None = None
    restored: str | None = None  # None: not asked; "yes"; or the error message
    stats: dict[str, Any] = field(default_factory=dict)  # depth_stats(depth), computed once in the worker
    encoded: Any = None  # what the request's ``encode`` made of it (the response body), in the worker too


def parse_camera(fx: float | None, fy: float | None, cx: float | None, cy: float | None, fov: float | None) -> Camera:
    """The intrinsics of a request (query parameters), or a 422 naming the bad one (a non-finite, non-positive
    or out-of-range value, or a centre without a focal length)."""
    try:
        return make_camera(fx, fy, cx, cy, fov)
    except OptionError as err:
        raise ServeError(422, "intrinsics: " + err.with_names(lambda name: name)) from None


def run_prediction(served: ServedModel, data: bytes, name: str, config: ServeConfig, extras: Extras,
                   assess: bool, restore: bool, stream: StreamPredictor | None = None,
                   camera: Camera | None = None, encode: Callable[[Prediction], Any] | None = None) -> Prediction:
    """Decode, assess/restore when asked, infer (worker thread) through the predict contract with ``camera``
    (the stream's own camera when ``stream`` is given, its filter applied after; None: the assumed one), then
    ``encode`` the result (the response body: PNG, .npy, PLY), so that the event loop only moves bytes.

    A router decides once (:meth:`Extras.decide`) and runs the experts of that decision
    (``predict_decided``): the route reported is the route used, and the policy does not run twice."""
    t0 = time.perf_counter()
    rgb = decode_image(data, name, config)
    t1 = time.perf_counter()
    report, quality = extras.assess(rgb) if assess else (None, None)
    restored = None
    if restore:
        rgb, error = extras.restore(rgb, report)
        restored = error or "yes"
    image = image_tensor(rgb)
    decision, route = extras.decide(served.model, image)
    t2 = time.perf_counter()
    cam = stream.camera if stream is not None else camera
    if decision is not None:
        depth = served.model.predict_decided(image[None], [decision], cam)[0, 0].numpy()
    else:  # a plain model (or a router whose decide failed: it then decides inside its own predict)
        depth = predict_depth(served.model, [image], cam)[0][0].numpy()
    if stream is not None:
        depth = stream.filter(depth, rgb)
    t3 = time.perf_counter()
    pred = Prediction(rgb, depth, (t1 - t0) * 1e3, (t3 - t2) * 1e3, quality, route, restored, depth_stats(depth))
    if encode is not None:
        pred.encoded = encode(pred)
    return pred


async def predict_request(request: Request, served: ServedModel, service: ServiceState, assess: bool, restore: bool,
                          camera: Camera, encode: Callable[[Prediction], Any] | None = None) -> Prediction:
    """Admit (503 when full), read the body (408 when too slow), run :func:`run_prediction` (and ``encode``)
    on the pool; ``service``: the :class:`rtdepth.serve.deps.ServiceState` (config, pool, panels)."""
    config, pool, extras = service.config, service.pool, service.extras
    check_extras(extras, assess, restore)
    async with pool.admit():
        try:
            data, name = await asyncio.wait_for(read_upload(request, config), config.upload_timeout)
        except asyncio.TimeoutError:
            raise ServeError(408, f"body: upload not received within {config.upload_timeout:g} s") from None
        return await pool.run(run_prediction, served, data, name, config, extras, assess, restore, None, camera,
                              encode)


def check_extras(extras: Extras, assess: bool, restore: bool) -> None:
    """400 when a request asks for a panel this service does not offer."""
    if assess and not extras.can_assess:
        raise bad_request("assess: quality assessment is not available in this service")
    if restore and not extras.can_restore:
        raise bad_request("restore: restoration is not available in this service")


def response_headers(served: ServedModel, pred: Prediction, t_start: float, camera: Camera | None = None) -> dict[str, str]:
    stats = pred.stats or depth_stats(pred.depth)
    h = {"X-Model": served.name, "X-Latency-Ms": f"{(time.perf_counter() - t_start) * 1e3:.2f}",
         "X-Inference-Ms": f"{pred.inference_ms:.2f}", "X-Decode-Ms": f"{pred.decode_ms:.2f}",
         "X-Image-Size": f"{stats['width']}x{stats['height']}"}
    if stats["min"] is not None:
        h.update({"X-Depth-Min": f"{stats['min']:.4f}", "X-Depth-Max": f"{stats['max']:.4f}",
                  "X-Depth-P2": f"{stats['p2']:.4f}", "X-Depth-P98": f"{stats['p98']:.4f}"})
    if camera is not None:
        K = camera.K(stats["width"], stats["height"])
        h["X-Intrinsics"] = f"{K[0, 0]:.4f},{K[1, 1]:.4f},{K[0, 2]:.4f},{K[1, 2]:.4f}"
        h["X-Intrinsics-Source"] = "assumed" if camera.assumed else "given"
    for key, value in (("X-Quality", pred.quality), ("X-Route", pred.route)):
        if value is not None:
            h[key] = json.dumps(value, ensure_ascii=True, separators=(",", ":"))[:6000]
    if pred.restored is not None:
        h["X-Restored"] = pred.restored[:300].encode("ascii", "replace").decode()
    return h
