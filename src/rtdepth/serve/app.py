"""The FastAPI application: REST endpoints, the WebSocket stream and the web page.

- ``POST /v1/depth?format=png16|npy|color|json`` — an image (multipart field ``file`` or the raw body) →
  16-bit PNG of millimetres at the input's size, ``.npy`` float32 metres, colour PNG, or JSON statistics;
- ``POST /v1/pointcloud`` — the same input → coloured binary PLY (intrinsics ``fx, fy, cx, cy`` or ``fov``;
  without them a 60° horizontal field of view is assumed and the response says so);
- ``GET /v1/models``, ``GET /v1/colormaps``, ``GET /healthz``;
- ``WS /v1/stream`` — binary frames in, per frame a JSON message and the depth out (:mod:`.stream`);
- a browser page from a foreign origin may neither open the WebSocket nor POST (403, :mod:`.origin`);
- ``GET /`` — the page (static files in ``rtdepth/serve/static``), ``/docs`` — OpenAPI.

Each route lives in its own module under :mod:`.routes` (one ``APIRouter`` each); what they share — the model
set, the pool, the settings, the panels, the camera of the query string — comes from :mod:`.deps`.
Every client error is a 4xx JSON body ``{"detail": message}`` naming the field; a busy pool answers 503.
"""

from __future__ import annotations

import contextlib
from typing import Any, AsyncIterator

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from .. import __version__
from .config import ServeConfig
from .deps import ServiceState
from .errors import ServeError
from .extras import Extras
from .models import ModelSet
from .origin import OriginGuard
from .pool import InferencePool
from .routes import ROUTERS
from .routes.page import STATIC


async def _serve_error(_: Request, err: ServeError) -> JSONResponse:
    return JSONResponse({"detail": err.message}, status_code=err.status, headers=err.headers)


def create_app(models: ModelSet | Any, config: ServeConfig | None = None, extras: Extras | None = None) -> FastAPI:
    """The service for ``models`` (a :class:`ModelSet`, or what its constructor takes: then loaded on
    ``config.backend``) under ``config``; ``extras``: the optional panels (default: the perception layer's)."""
    config = config or ServeConfig()
    if not isinstance(models, ModelSet):
        models = ModelSet(models, config.backend, config.precision, config.threads)
    pool = InferencePool(config.workers, config.queue)

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        pool.shutdown()

    app = FastAPI(title="rtdepth", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Real-time monocular metric depth: REST, WebSocket and a web page.")
    app.state.models, app.state.config, app.state.pool = models, config, pool
    app.state.extras = extras or Extras()
    app.state.service = ServiceState(models, config, pool, app.state.extras)  # what the routes' `Service` reads
    app.add_exception_handler(ServeError, _serve_error)
    for router in ROUTERS:
        app.include_router(router)
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.add_middleware(OriginGuard, allow=config.allow_origins)  # a foreign page's POST: 403, nothing predicted
    return app
