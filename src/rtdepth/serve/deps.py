"""Shared dependencies of the routes: the service's state (models, pool, settings, panels) and the camera.

Each is an ``Annotated[..., Depends(...)]`` alias, so a route declares what it uses in its signature
(``models: Models, camera: CameraParams``) and FastAPI resolves it per request from ``app.state`` (set once by
:func:`rtdepth.serve.app.create_app`) or from the query string. The aliases work for HTTP routes and the
WebSocket alike (they take the :class:`~starlette.requests.HTTPConnection` both share). They are ``async``
on purpose: FastAPI runs a plain ``def`` dependency in a worker thread, one thread hop per dependency per
request (``benchmarks/serve_overhead.py`` measured it), while these only read attributes.
"""

from __future__ import annotations

from typing import Annotated, Optional

from fastapi import Depends, Query
from starlette.requests import HTTPConnection

from ..data.camera import Camera
from .config import ServeConfig
from .extras import Extras
from .models import ModelSet
from .pool import InferencePool
from .predict import parse_camera


async def get_models(conn: HTTPConnection) -> ModelSet:
    return conn.app.state.models


async def get_pool(conn: HTTPConnection) -> InferencePool:
    return conn.app.state.pool


async def get_config(conn: HTTPConnection) -> ServeConfig:
    return conn.app.state.config


async def get_extras(conn: HTTPConnection) -> Extras:
    return conn.app.state.extras


async def camera_params(fx: Optional[float] = Query(None, description="focal length x in pixels of the input"),
                  fy: Optional[float] = Query(None, description="focal length y in pixels (default fx)"),
                  cx: Optional[float] = Query(None, description="principal point x in pixels (default the centre)"),
                  cy: Optional[float] = Query(None, description="principal point y in pixels (default the centre)"),
                  fov: Optional[float] = Query(None, description="horizontal field of view, degrees (instead of fx)"),
                  ) -> Camera:
    """The request's camera from the query string (none: the assumed 60° camera); 422 naming a bad value."""
    return parse_camera(fx, fy, cx, cy, fov)


Models = Annotated[ModelSet, Depends(get_models)]
Pool = Annotated[InferencePool, Depends(get_pool)]
Config = Annotated[ServeConfig, Depends(get_config)]
Panels = Annotated[Extras, Depends(get_extras)]
CameraParams = Annotated[Camera, Depends(camera_params)]

__all__ = ["CameraParams", "Config", "Models", "Panels", "Pool", "camera_params", "get_config", "get_extras",
           "get_models", "get_pool"]
