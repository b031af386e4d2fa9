"""The FastAPI application: REST endpoints, the WebSocket stream and the web page.

- ``POST /v1/depth?format=png16|npy|color|json`` — an image (multipart field ``file`` or the raw body) →
  16-bit PNG of millimetres at the input's size, ``.npy`` float32 metres, colour PNG, or JSON statistics;
- ``POST /v1/pointcloud`` — the same input → coloured binary PLY (intrinsics ``fx, fy, cx, cy`` or ``fov``;
  without them a 60° horizontal field of view is assumed and the response says so);
- ``GET /v1/models``, ``GET /v1/colormaps``, ``GET /healthz``;
- ``WS /v1/stream`` — binary frames in, per frame a JSON message and the depth out (:mod:`.stream`);
- ``GET /`` — the page (static files in ``rtdepth/serve/static``), ``/docs`` — OpenAPI.

Every client error is a 4xx JSON body ``{"detail": message}`` naming the field; a busy pool answers 503.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from importlib import resources
from pathlib import Path
from typing import Any, AsyncIterator, Literal, Optional

import numpy as np
from fastapi import FastAPI, Query, Request, WebSocket
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from ..engine.colormap import COLORMAPS, apply_colormap
from ..engine.temporal import TEMPORAL_MODES
from .config import ServeConfig
from .encode import MEDIA_TYPES, color_bytes, depth_stats, npy_bytes, ply_bytes, png16_bytes
from .errors import ServeError
from .extras import Extras
from .models import ModelSet, ServedModel
from .pool import InferencePool
from ..data.camera import Camera
from .predict import Prediction, check_extras, parse_camera, response_headers, run_prediction
from .stream import stream_frames
from .upload import IMAGE_BODY, read_upload

STATIC = Path(str(resources.files("rtdepth.serve") / "static"))


def create_app(models: ModelSet | Any, config: ServeConfig | None = None) -> FastAPI:
    """The service for ``models`` (a :class:`ModelSet` or what its constructor takes) under ``config``."""
    config = config or ServeConfig()
    models = models if isinstance(models, ModelSet) else ModelSet(models)
    extras = Extras()
    pool = InferencePool(config.workers, config.queue)

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        pool.shutdown()

    app = FastAPI(title="rtdepth", version="0.1.0", lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Real-time monocular metric depth: REST, WebSocket and a web page.")
    app.state.models, app.state.config, app.state.pool, app.state.extras = models, config, pool, extras

    @app.exception_handler(ServeError)
    async def _serve_error(_: Request, err: ServeError) -> JSONResponse:
        return JSONResponse({"detail": err.message}, status_code=err.status, headers=err.headers)

    @app.get("/healthz", tags=["service"])
    async def healthz() -> dict[str, Any]:
        """Liveness and the pool's load (requests in flight, running, waiting, served, rejected)."""
        return {"status": "shutting down" if pool.closed else "ok", "models": models.names(),
                "pool": pool.stats()}

    @app.get("/v1/models", tags=["models"])
    async def list_models() -> dict[str, Any]:
        """The models this service holds (the first is the default) and the optional layers available."""
        return {"models": models.describe(), "default": models.default, "capabilities": extras.capabilities(),
                "temporal_modes": list(TEMPORAL_MODES),
                "limits": {"max_upload_bytes": config.max_upload_bytes, "max_pixels": config.max_pixels,
                           "max_side": config.max_side, "max_points": config.max_points}}

    @app.get("/v1/colormaps", tags=["models"])
    async def colormaps() -> dict[str, Any]:
        """The 256-entry RGB tables of the colour maps (index 0 = far end, 255 = near end)."""
        t = np.linspace(0.0, 1.0, 256)[None, :]
        return {name: apply_colormap(t, name)[0].tolist() for name in COLORMAPS}

    async def predict_request(request: Request, model: str | None, assess: bool,
                              restore: bool, camera: Camera) -> tuple[ServedModel, Prediction, float]:
        t_start = time.perf_counter()
        served = models.get(model)
        check_extras(extras, assess, restore)
        async with pool.admit():
            try:
                data, name = await asyncio.wait_for(read_upload(request, config), config.upload_timeout)
            except asyncio.TimeoutError:
                raise ServeError(408, f"body: upload not received within {config.upload_timeout:g} s") from None
            pred = await pool.run(run_prediction, served, data, name, config, extras, assess, restore, None, camera)
        return served, pred, t_start

    @app.post("/v1/depth", tags=["depth"], openapi_extra={"requestBody": IMAGE_BODY},
              responses={200: {"content": {"image/png": {}, "application/x-npy": {}, "application/json": {}},
                               "description": "depth in the requested format"},
                         400: {"description": "corrupt or empty image, bad parameter"},
                         422: {"description": "invalid intrinsics (non-finite, not positive, out of range)"},
                         408: {"description": "upload too slow"}, 413: {"description": "upload or image too large"},
                         415: {"description": "not an image"},
                         503: {"description": "busy (retry after the Retry-After header)"}})
    async def depth(request: Request,
                    format: Literal["png16", "npy", "color", "json"] = Query(
                        "png16", description="png16: uint16 PNG in millimetres (0 = invalid); npy: float32 metres; "
                                             "color: colour-mapped PNG; json: statistics"),
                    model: Optional[str] = Query(None, description="model name (GET /v1/models); default first"),
                    colormap: Literal["turbo", "plasma", "magma", "gray"] = Query("turbo"),
                    fx: Optional[float] = Query(None, description="focal length x in pixels of the input"),
                    fy: Optional[float] = Query(None), cx: Optional[float] = Query(None),
                    cy: Optional[float] = Query(None),
                    fov: Optional[float] = Query(None, description="horizontal field of view, degrees (instead of fx)"),
                    assess: bool = Query(False, description="add the image-quality report (needs rtdepth.perception)"),
                    restore: bool = Query(False, description="restore the image first (needs rtdepth.perception)"),
                    ) -> Response:
        """Metric depth of one image at the image's size."""
        camera = parse_camera(fx, fy, cx, cy, fov)
        served, pred, t_start = await predict_request(request, model, assess, restore, camera)
        headers = response_headers(served, pred, t_start, camera)
        if format == "png16":
            if pred.depth.max() > 65.535:
                headers["X-Depth-Saturated"] = "true"
            return Response(png16_bytes(pred.depth), media_type=MEDIA_TYPES["png16"], headers=headers)
        if format == "npy":
            return Response(npy_bytes(pred.depth), media_type=MEDIA_TYPES["npy"], headers=headers)
        if format == "color":
            return Response(color_bytes(pred.depth, colormap), media_type=MEDIA_TYPES["color"], headers=headers)
        stats = depth_stats(pred.depth)
        K = camera.K(stats["width"], stats["height"])
        body = {"model": served.name, "depth": stats, "intrinsics": {**camera.describe(), "K": K.tolist()},
                "latency_ms": float(headers["X-Latency-Ms"]), "inference_ms": pred.inference_ms,
                "decode_ms": pred.decode_ms, "quality": pred.quality, "route": pred.route,
                "restored": pred.restored}
        return JSONResponse(body, headers=headers)

    @app.post("/v1/pointcloud", tags=["depth"], openapi_extra={"requestBody": IMAGE_BODY},
              responses={200: {"content": {"application/x-ply": {}}, "description": "binary little-endian PLY"}})
    async def pointcloud(request: Request, model: Optional[str] = Query(None),
                         fx: Optional[float] = Query(None), fy: Optional[float] = Query(None),
                         cx: Optional[float] = Query(None), cy: Optional[float] = Query(None),
                         fov: Optional[float] = Query(None, description="horizontal field of view, degrees"),
                         max_points: Optional[int] = Query(None, ge=1, description="cap on points (strides)"),
                         assess: bool = Query(False), restore: bool = Query(False)) -> Response:
        """Coloured point cloud of one image (camera frame: x right, y down, z forward, metres)."""
        camera = parse_camera(fx, fy, cx, cy, fov)
        cap = min(max_points or config.max_points, config.max_points)
        served, pred, t_start = await predict_request(request, model, assess, restore, camera)
        stats = depth_stats(pred.depth)
        body, n, stride = ply_bytes(pred.depth, camera.K(stats["width"], stats["height"]), pred.rgb, cap)
        headers = response_headers(served, pred, t_start, camera)
        headers.update({"X-Points": str(n), "X-Stride": str(stride),
                        "Content-Disposition": 'attachment; filename="depth.ply"'})
        return Response(body, media_type=MEDIA_TYPES["ply"], headers=headers)

    @app.websocket("/v1/stream")
    async def stream(ws: WebSocket) -> None:
        """Frames in (binary), JSON + depth (.npy) out per frame; settings as query string or text messages."""
        await stream_frames(ws, models, config, pool, extras)

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        """Swagger UI from the package's own copy (FastAPI's default loads it from a CDN)."""
        return get_swagger_ui_html(openapi_url=app.openapi_url or "/openapi.json", title="rtdepth API",
                                   swagger_js_url="/static/vendor/swagger-ui/swagger-ui-bundle.js",
                                   swagger_css_url="/static/vendor/swagger-ui/swagger-ui.css",
                                   swagger_favicon_url="data:,")

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
