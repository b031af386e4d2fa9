"""``POST /v1/pointcloud``: a coloured binary PLY of one image's depth, back-projected with the camera."""

from __future__ import annotations

import time
from typing import Optional

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from ..deps import CameraParams, Config, Models, Panels, Pool
from ..encode import MEDIA_TYPES, ply_bytes
from ..predict import predict_request, response_headers
from ..upload import IMAGE_BODY

router = APIRouter(tags=["depth"])


@router.post("/v1/pointcloud", openapi_extra={"requestBody": IMAGE_BODY},
             responses={200: {"content": {"application/x-ply": {}}, "description": "binary little-endian PLY"}})
async def pointcloud(request: Request, models: Models, config: Config, pool: Pool, extras: Panels,
                     camera: CameraParams, model: Optional[str] = Query(None),
                     max_points: Optional[int] = Query(None, ge=1, description="cap on points (strides)"),
                     assess: bool = Query(False), restore: bool = Query(False)) -> Response:
    """Coloured point cloud of one image (camera frame: x right, y down, z forward, metres)."""
    t_start = time.perf_counter()
    cap = min(max_points or config.max_points, config.max_points)
    served = models.get(model)
    pred = await predict_request(request, served, config, pool, extras, assess, restore, camera)
    K = camera.K(pred.stats["width"], pred.stats["height"])
    body, n, stride = ply_bytes(pred.depth, K, pred.rgb, cap)
    headers = response_headers(served, pred, t_start, camera)
    headers.update({"X-Points": str(n), "X-Stride": str(stride),
                    "Content-Disposition": 'attachment; filename="depth.ply"'})
    return Response(body, media_type=MEDIA_TYPES["ply"], headers=headers)
