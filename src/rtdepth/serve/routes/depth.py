"""``POST /v1/depth?format=png16|npy|color|json``: metric depth of one image at the image's size."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response

from ..deps import DepthQuery, Service
from ..encode import MEDIA_TYPES, color_bytes, npy_bytes, png16_bytes
from ..predict import predict_request, response_headers
from ..upload import IMAGE_BODY

router = APIRouter(tags=["depth"])

#: the body of each format, made in the worker thread after the prediction (``json``: here, from the statistics)
ENCODERS = {"png16": lambda depth, _: png16_bytes(depth), "npy": lambda depth, _: npy_bytes(depth),
            "color": color_bytes, "json": None}

RESPONSES = {200: {"content": {"image/png": {}, "application/x-npy": {}, "application/json": {}},
                   "description": "depth in the requested format"},
             400: {"description": "corrupt or empty image, bad parameter"},
             422: {"description": "invalid intrinsics (non-finite, not positive, out of range)"},
             408: {"description": "upload too slow"}, 413: {"description": "upload or image too large"},
             415: {"description": "not an image"},
             503: {"description": "busy (retry after the Retry-After header)"}}


@router.post("/v1/depth", openapi_extra={"requestBody": IMAGE_BODY}, responses=RESPONSES)
async def depth(request: Request, service: Service, query: Annotated[DepthQuery, Query()]) -> Response:
    """Metric depth of one image at the image's size."""
    t_start = time.perf_counter()
    camera = query.camera()
    served = service.models.get(query.model)
    fmt, colormap = query.format, query.colormap
    encode = ENCODERS[fmt]
    pred = await predict_request(request, served, service, query.assess, query.restore, camera,
                                 None if encode is None else lambda p: encode(p.depth, colormap))
    headers = response_headers(served, pred, t_start, camera)
    if fmt == "json":
        K = camera.K(pred.stats["width"], pred.stats["height"])
        body = {"model": served.name, "depth": pred.stats, "intrinsics": {**camera.describe(), "K": K.tolist()},
                "latency_ms": float(headers["X-Latency-Ms"]), "inference_ms": pred.inference_ms,
                "decode_ms": pred.decode_ms, "quality": pred.quality, "route": pred.route, "restored": pred.restored}
        return JSONResponse(body, headers=headers)
    if fmt == "png16" and pred.stats["max"] is not None and pred.stats["max"] > 65.535:
        headers["X-Depth-Saturated"] = "true"
    return Response(pred.encoded, media_type=MEDIA_TYPES[fmt], headers=headers)
