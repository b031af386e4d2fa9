"""The FastAPI application: REST endpoints, the WebSocket stream and the web page.

- ``POST /v1/depth?format=png16|npy|color|json`` — an image (multipart field ``file`` or the raw body) →
  16-bit PNG of millimetres at the input's size, ``.npy`` float32 metres, colour PNG, or JSON statistics;
- ``POST /v1/pointcloud`` — the same input → coloured binary PLY (intrinsics ``fx, fy, cx, cy`` or ``fov``;
  without them a 60° horizontal field of view is assumed and the response says so);
- ``GET /v1/models``, ``GET /v1/colormaps``, ``GET /healthz``;
- ``WS /v1/stream`` — binary frames in, per frame a JSON message (latency, statistics, filter state) and
  the depth (.npy bytes) out, with temporal filtering (:mod:`rtdepth.engine.temporal`);
- ``GET /`` — the page (static files in ``rtdepth/serve/static``), ``/docs`` — OpenAPI.

Every client error is a 4xx JSON body ``{"detail": message}`` naming the field; a busy pool answers 503.
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, AsyncIterator, Literal, Optional

import numpy as np
from fastapi import FastAPI, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.formparsers import MultiPartException, MultiPartParser

from ..engine.colormap import COLORMAPS, apply_colormap
from ..engine.predict import Camera, make_camera
from ..engine.temporal import TEMPORAL_MODES, StreamPredictor, TemporalFilter
from .config import ServeConfig
from .encode import (FORMATS, MEDIA_TYPES, color_bytes, depth_stats, npy_bytes, ply_bytes, png16_bytes)
from .errors import ServeError, bad_request, too_large
from .extras import Extras
from .images import check_content_type, decode_image
from .models import ModelSet, ServedModel
from .pool import InferencePool

STATIC = Path(str(resources.files("rtdepth.serve") / "static"))
#: bytes a multipart envelope may add around a file of ``max_upload_bytes``
MULTIPART_OVERHEAD = 16 * 1024

_IMAGE_BODY = {"content": {
    "multipart/form-data": {"schema": {"type": "object", "required": ["file"],
                                       "properties": {"file": {"type": "string", "format": "binary"}}}},
    "image/png": {"schema": {"type": "string", "format": "binary"}},
    "image/jpeg": {"schema": {"type": "string", "format": "binary"}},
    "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
}, "required": True, "description": "the image: a multipart field `file`, or the raw bytes as the body"}


@dataclass
class Prediction:
    rgb: np.ndarray
    depth: np.ndarray
    decode_ms: float
    inference_ms: float
    quality: dict[str, Any] | None = None
    route: dict[str, Any] | None = None
    restored: str | None = None  # None: not asked; "yes"; or the error message


def _camera(fx: float | None, fy: float | None, cx: float | None, cy: float | None, fov: float | None) -> Camera:
    try:
        return make_camera(fx, fy, cx, cy, fov)
    except ValueError as err:
        raise bad_request("intrinsics: " + str(err).replace("--", "")) from None


async def _limited(request: Request, limit: int) -> AsyncIterator[bytes]:
    total = 0
    async for chunk in request.stream():
        total += len(chunk)
        if total > limit:
            raise too_large(f"body: upload exceeds the limit of {limit} bytes")
        yield chunk


async def read_upload(request: Request, config: ServeConfig) -> tuple[bytes, str]:
    """The uploaded image bytes and a name for messages; 4xx for a missing, oversize or non-image upload."""
    ctype = request.headers.get("content-type", "")
    multipart = ctype.lower().startswith("multipart/form-data")
    limit = config.max_upload_bytes + (MULTIPART_OVERHEAD if multipart else 0)
    length = request.headers.get("content-length")
    if length is not None:
        try:
            n = int(length)
        except ValueError:
            raise bad_request(f"content-length: not an integer ({length!r})") from None
        if n > limit:
            raise too_large(f"body: {n} bytes exceed the upload limit of {config.max_upload_bytes} bytes")
    if not multipart:
        check_content_type(ctype, "body")
        data = b"".join([c async for c in _limited(request, limit)])
        if not data:
            raise bad_request("body: empty request; send an image as the body or as multipart field 'file'")
        return data, "upload"
    parser = MultiPartParser(request.headers, _limited(request, limit), max_files=1, max_fields=16)
    try:
        form = await parser.parse()
    except MultiPartException as err:
        raise bad_request(f"multipart: {err.message}") from None
    try:
        item = form.get("file")
        if item is None or isinstance(item, str):
            fields = ", ".join(form.keys()) or "none"
            raise bad_request(f"multipart: field 'file' with an image is missing (fields sent: {fields})")
        name = f"file {item.filename!r}" if item.filename else "file"
        check_content_type(item.content_type, name)
        data = await item.read()
        if len(data) > config.max_upload_bytes:
            raise too_large(f"{name}: {len(data)} bytes exceed the upload limit of {config.max_upload_bytes} bytes")
        if not data:
            raise bad_request(f"{name}: empty file (0 bytes)")
        return data, name
    finally:
        await form.close()


def _predict(served: ServedModel, data: bytes, name: str, config: ServeConfig, extras: Extras,
             assess: bool, restore: bool, stream: StreamPredictor | None = None) -> Prediction:
    """Decode, assess/restore when asked, route when the model is a router, infer (worker thread)."""
    t0 = time.perf_counter()
    rgb = decode_image(data, name, config)
    t1 = time.perf_counter()
    report, quality = extras.assess(rgb) if assess else (None, None)
    restored = None
    if restore:
        rgb, error = extras.restore(rgb, report)
        restored = error or "yes"
    route = extras.decide(served.model, rgb)
    t2 = time.perf_counter()
    predictor = stream or StreamPredictor(served.model, "off")
    raw = predictor.raw(rgb)
    depth = predictor.filter(raw, rgb) if stream is not None else raw
    t3 = time.perf_counter()
    return Prediction(rgb, depth, (t1 - t0) * 1e3, (t3 - t2) * 1e3, quality, route, restored)


def _headers(served: ServedModel, pred: Prediction, t_start: float, camera: Camera | None = None) -> dict[str, str]:
    stats = depth_stats(pred.depth)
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

    app = FastAPI(title="rtdepth", version="0.1.0", lifespan=lifespan,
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

    def check_extras(assess: bool, restore: bool) -> None:
        if assess and not extras.can_assess:
            raise bad_request("assess: quality assessment is not available (rtdepth.perception is not installed)")
        if restore and not extras.can_restore:
            raise bad_request("restore: restoration is not available (rtdepth.perception is not installed)")

    async def predict_request(request: Request, model: str | None, assess: bool,
                              restore: bool) -> tuple[ServedModel, Prediction, float]:
        t_start = time.perf_counter()
        served = models.get(model)
        check_extras(assess, restore)
        async with pool.admit():
            data, name = await read_upload(request, config)
            pred = await pool.run(_predict, served, data, name, config, extras, assess, restore)
        return served, pred, t_start

    @app.post("/v1/depth", tags=["depth"], openapi_extra={"requestBody": _IMAGE_BODY},
              responses={200: {"content": {"image/png": {}, "application/x-npy": {}, "application/json": {}},
                               "description": "depth in the requested format"},
                         400: {"description": "corrupt or empty image, bad parameter"},
                         413: {"description": "upload or image too large"}, 415: {"description": "not an image"},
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
        camera = _camera(fx, fy, cx, cy, fov)
        served, pred, t_start = await predict_request(request, model, assess, restore)
        headers = _headers(served, pred, t_start, camera)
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

    @app.post("/v1/pointcloud", tags=["depth"], openapi_extra={"requestBody": _IMAGE_BODY},
              responses={200: {"content": {"application/x-ply": {}}, "description": "binary little-endian PLY"}})
    async def pointcloud(request: Request, model: Optional[str] = Query(None),
                         fx: Optional[float] = Query(None), fy: Optional[float] = Query(None),
                         cx: Optional[float] = Query(None), cy: Optional[float] = Query(None),
                         fov: Optional[float] = Query(None, description="horizontal field of view, degrees"),
                         max_points: Optional[int] = Query(None, ge=1, description="cap on points (strides)"),
                         assess: bool = Query(False), restore: bool = Query(False)) -> Response:
        """Coloured point cloud of one image (camera frame: x right, y down, z forward, metres)."""
        camera = _camera(fx, fy, cx, cy, fov)
        cap = min(max_points or config.max_points, config.max_points)
        served, pred, t_start = await predict_request(request, model, assess, restore)
        stats = depth_stats(pred.depth)
        body, n, stride = ply_bytes(pred.depth, camera.K(stats["width"], stats["height"]), pred.rgb, cap)
        headers = _headers(served, pred, t_start, camera)
        headers.update({"X-Points": str(n), "X-Stride": str(stride),
                        "Content-Disposition": 'attachment; filename="depth.ply"'})
        return Response(body, media_type=MEDIA_TYPES["ply"], headers=headers)

    @app.websocket("/v1/stream")
    async def stream(ws: WebSocket) -> None:
        """Frames in (binary: an encoded image; text: JSON settings), per frame JSON + depth out.

        Settings (query string at connect, or a text message later): ``model``, ``temporal`` (off|ema|flow),
        ``alpha``, ``output`` (npy|none), ``assess`` and ``restore`` (bool); every settings message restarts the
        filter (send ``{"reset": true}`` at a cut).
        """
        await ws.accept()
        settings: dict[str, Any] = {"model": None, "temporal": "ema", "alpha": 0.3, "output": "npy",
                                    "assess": False, "restore": False}

        def configure(update: dict[str, Any]) -> tuple[ServedModel, StreamPredictor]:
            unknown = set(update) - set(settings) - {"reset"}
            if unknown:
                raise bad_request(f"settings: unknown key(s) {sorted(unknown)}; known: {sorted(settings)}")
            new = {**settings, **{k: v for k, v in update.items() if k != "reset"}}
            if new["output"] not in ("npy", "none"):
                raise bad_request(f"output: must be 'npy' or 'none', got {new['output']!r}")
            try:
                new["alpha"] = float(new["alpha"])
                for key in ("assess", "restore"):
                    new[key] = str(new[key]).lower() in ("1", "true", "yes")
                flt = TemporalFilter(str(new["temporal"]), alpha=new["alpha"])
            except (TypeError, ValueError) as err:
                raise bad_request(f"temporal: {err}") from None
            check_extras(new["assess"], new["restore"])
            served_ = models.get(new["model"])
            settings.update(new)
            return served_, StreamPredictor(served_.model, flt)

        try:
            try:
                served, predictor = configure(dict(ws.query_params))
            except ServeError as err:
                await ws.send_json({"type": "error", "status": err.status, "message": err.message})
                await ws.close(code=1008)
                return
            await ws.send_json({"type": "ready", "settings": settings, "model": served.name})
            frame = 0
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                t_start = time.perf_counter()
                if msg.get("text") is not None:
                    try:
                        update = json.loads(msg["text"])
                        if not isinstance(update, dict):
                            raise bad_request("settings: send a JSON object")
                        served, predictor = configure(update)
                        await ws.send_json({"type": "ready", "settings": settings, "model": served.name})
                    except json.JSONDecodeError as err:
                        await ws.send_json({"type": "error", "status": 400, "message": f"settings: invalid JSON ({err})"})
                    except ServeError as err:
                        await ws.send_json({"type": "error", "status": err.status, "message": err.message})
                    continue
                data = msg.get("bytes") or b""
                try:
                    if len(data) > config.max_upload_bytes:
                        raise too_large(f"frame {frame}: {len(data)} bytes exceed the limit of "
                                        f"{config.max_upload_bytes} bytes")
                    async with pool.admit():
                        pred = await pool.run(_predict, served, data, f"frame {frame}", config, extras,
                                              settings["assess"], settings["restore"], predictor)
                except ServeError as err:
                    await ws.send_json({"type": "error", "frame": frame, "status": err.status, "message": err.message})
                    frame += 1
                    continue
                payload = npy_bytes(pred.depth) if settings["output"] == "npy" else None
                await ws.send_json({"type": "depth", "frame": frame, "model": served.name,
                                    "latency_ms": (time.perf_counter() - t_start) * 1e3,
                                    "inference_ms": pred.inference_ms, "decode_ms": pred.decode_ms,
                                    "depth": depth_stats(pred.depth), "temporal": {
                                        "mode": settings["temporal"], **predictor.filter.last},
                                    "quality": pred.quality, "route": pred.route, "restored": pred.restored,
                                    "bytes": 0 if payload is None else len(payload)})
                if payload is not None:
                    await ws.send_bytes(payload)
                frame += 1
        except WebSocketDisconnect:
            return

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    return app
