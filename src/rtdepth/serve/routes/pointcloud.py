"""``POST /v1/pointcloud``: a coloured binary PLY of one image's depth, back-projected with the camera."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from ..deps import PointcloudQuery, Service
from ..encode import MEDIA_TYPES, ply_bytes
from ..predict import predict_request, response_headers
from ..upload import IMAGE_BODY

router = APIRouter(tags=["depth"])


@router.post("/v1/pointcloud", openapi_extra={"requestBody": IMAGE_BODY},
             responses={200: {"content": {"application/x-ply": {}}, "description": "binary little-endian PLY"}})
async def pointcloud(request: Request, service: Service, query: Annotated[PointcloudQuery, Query()]) -> Response:
    """Coloured point cloud of one image (camera frame: x right, y down, z forward, metres)."""
    t_start = time.perf_counter()
    camera = query.camera()
    cap = min(query.max_points or service.config.max_points, service.config.max_points)
    served = service.models.get(query.model)
    pred = await predict_request(request, served, service, query.assess, query.restore, camera,
                                 lambda p: ply_bytes(p.depth, camera.K(p.stats["width"], p.stats["height"]), p.rgb,
                                                     cap))  # in the worker thread
    body, n, stride = pred.encoded
    headers = response_headers(served, pred, t_start, camera)
    headers.update({"X-Points": str(n), "X-Stride": str(stride),
                    "Content-Disposition": 'attachment; filename="depth.ply"'})
    return Response(body, media_type=MEDIA_TYPES["ply"], headers=headers)
