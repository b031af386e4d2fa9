"""``GET /`` (the page, ``rtdepth/serve/static``) and ``GET /docs`` (Swagger UI from the package's own copy)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse

STATIC = Path(str(resources.files("rtdepth.serve") / "static"))

router = APIRouter(include_in_schema=False)


@router.get("/docs")
async def docs(request: Request) -> HTMLResponse:
    """Swagger UI from the package's own copy (FastAPI's default loads it from a CDN)."""
    return get_swagger_ui_html(openapi_url=request.app.openapi_url or "/openapi.json", title="rtdepth API",
                               swagger_js_url="/static/vendor/swagger-ui/swagger-ui-bundle.js",
                               swagger_css_url="/static/vendor/swagger-ui/swagger-ui.css",
                               swagger_favicon_url="data:,")


@router.get("/")
async def index() -> FileResponse:
    return FileResponse(STATIC / "index.html", media_type="text/html")
