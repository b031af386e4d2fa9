"""Shared dependencies of the routes: the service's state (models, pool, settings, panels) and the query models.

A route declares what it uses in its signature: ``service: Service`` (the :class:`ServiceState` that
:func:`rtdepth.serve.app.create_app` puts on ``app.state`` once) and one query model (``query:
Annotated[DepthQuery, Query()]``: the options and the camera of the query string, validated in one pydantic
call and listed in the OpenAPI schema field by field). Both cost little per request on purpose: FastAPI
validates each separately declared parameter and each sub-dependency on its own (ten query parameters and five
dependencies were more than half of the event loop's CPU time per request, ``benchmarks/serve_overhead.py``),
and runs a plain ``def`` dependency in a worker thread (one thread hop each), so ``get_service`` is ``async``
and only reads an attribute. The aliases work for HTTP routes and the WebSocket alike (they take the
:class:`~starlette.requests.HTTPConnection` both share).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal, Optional

from fastapi import Depends
from pydantic import BaseModel, Field
from starlette.requests import HTTPConnection

from ..data.camera import Camera
from .config import ServeConfig
from .extras import Extras
from .models import ModelSet
from .pool import InferencePool
from .predict import parse_camera


@dataclass(frozen=True)
class ServiceState:
    """What every route may use: the models, the settings, the pool and the optional panels."""

    models: ModelSet
    config: ServeConfig
    pool: InferencePool
    extras: Extras


async def get_service(conn: HTTPConnection) -> ServiceState:
    return conn.app.state.service


Service = Annotated[ServiceState, Depends(get_service)]


class CameraQuery(BaseModel):
    """The camera of a request (none: the assumed 60° camera); :meth:`camera` gives a 422 naming a bad value."""

    fx: Optional[float] = Field(None, description="focal length x in pixels of the input")
    fy: Optional[float] = Field(None, description="focal length y in pixels (default fx)")
    cx: Optional[float] = Field(None, description="principal point x in pixels (default the centre)")
    cy: Optional[float] = Field(None, description="principal point y in pixels (default the centre)")
    fov: Optional[float] = Field(None, description="horizontal field of view, degrees (instead of fx)")
    model: Optional[str] = Field(None, description="model name (GET /v1/models); default first")
    assess: bool = Field(False, description="add the image-quality report (rtdepth.perception)")
    restore: bool = Field(False, description="restore the image first (rtdepth.perception)")

    def camera(self) -> Camera:
        return parse_camera(self.fx, self.fy, self.cx, self.cy, self.fov)


class DepthQuery(CameraQuery):
    """``POST /v1/depth``'s query string."""

    format: Literal["png16", "npy", "color", "json"] = Field(
        "png16", description="png16: uint16 PNG in millimetres (0 = invalid); npy: float32 metres; "
                             "color: colour-mapped PNG; json: statistics")
    colormap: Literal["turbo", "plasma", "magma", "gray"] = "turbo"


class PointcloudQuery(CameraQuery):
    """``POST /v1/pointcloud``'s query string."""

    max_points: Optional[int] = Field(None, ge=1, description="cap on points (strides)")


__all__ = ["CameraQuery", "DepthQuery", "PointcloudQuery", "Service", "ServiceState", "get_service"]
