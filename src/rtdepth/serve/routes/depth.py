"""``POST /v1/depth?format=png16|npy|color|json``: metric depth of one image at the image's size."""

from __future__ import annotations

import time
from typing import Literal, Optional

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response

from ..deps import CameraParams, Config, Models, Panels, Pool
from ..encode import MEDIA_TYPES, color_bytes, npy_bytes, png16_bytes
from ..predict import predict_request, response_headers
from ..upload import IMAGE_BODY

router = APIRouter(tags=["depth"])

RESPONSES = {200: {"content": {"image/png": {}, "application/x-npy": {}, "application/json": {}},
                   "description": "depth in the requested format"},
             400: {"description": "corrupt or empty image, bad parameter"},
             422: {"description": "invalid intrinsics (non-finite, not positive, out of range)"},
             408: {"description": "upload too slow"}, 413: {"description": "upload or image too large"},
             415: {"description": "not an image"},
             503: {"description": "busy (retry after the Retry-After header)"}}


@router.post("/v1/depth", openapi_extra={"requestBody": IMAGE_BODY}, responses=RESPONSES)
async def depth(request: Request, models: Models, config: Config, pool: Pool, extras: Panels, camera: CameraParams,
                format: Literal["png16", "npy", "color", "json"] = Query(
                    "png16", description="png16: uint16 PNG in millimetres (0 = invalid); npy: float32 metres; "
                                         "color: colour-mapped PNG; json: statistics"),
                model: Optional[str] = Query(None, description="model name (GET /v1/models); default first"),
                colormap: Literal["turbo", "plasma", "magma", "gray"] = Query("turbo"),
                assess: bool = Query(False, description="add the image-quality report (rtdepth.perception)"),
                restore: bool = Query(False, description="restore the image first (rtdepth.perception)"),
                ) -> Response:
    """Metric depth of one image at the image's size."""
    t_start = time.perf_counter()
    served = models.get(model)
    pred = await predict_request(request, served, config, pool, extras, assess, restore, camera)
    headers = response_headers(served, pred, t_start, camera)
    if format == "png16":
        if pred.stats["max"] is not None and pred.stats["max"] > 65.535:
            headers["X-Depth-Saturated"] = "true"
        return Response(png16_bytes(pred.depth), media_type=MEDIA_TYPES["png16"], headers=headers)
    if format == "npy":
        return Response(npy_bytes(pred.depth), media_type=MEDIA_TYPES["npy"], headers=headers)
    if format == "color":
        return Response(color_bytes(pred.depth, colormap), media_type=MEDIA_TYPES["color"], headers=headers)
    K = camera.K(pred.stats["width"], pred.stats["height"])
    body = {"model": served.name, "depth": pred.stats, "intrinsics": {**camera.describe(), "K": K.tolist()},
            "latency_ms": float(headers["X-Latency-Ms"]), "inference_ms": pred.inference_ms,
            "decode_ms": pred.decode_ms, "quality": pred.quality, "route": pred.route, "restored": pred.restored}
    return JSONResponse(body, headers=headers)
