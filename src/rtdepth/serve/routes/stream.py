"""``WS /v1/stream``: frames in, per frame a JSON message and the depth out (:mod:`rtdepth.serve.stream`).

The handshake is checked first (:mod:`rtdepth.serve.origin`): a browser page from another origin than the
service's own or the allow-list is refused with HTTP 403 before the connection is accepted.
"""

from __future__ import annotations

from fastapi import APIRouter, WebSocket

from ..deps import Service
from ..origin import origin_allowed
from ..stream import stream_frames

router = APIRouter()


@router.websocket("/v1/stream")
async def stream(ws: WebSocket, service: Service) -> None:
    """Frames in (binary), JSON + depth (.npy) out per frame; settings as query string or text messages."""
    if not origin_allowed(ws.headers.get("origin"), ws.headers.get("host"), service.config.allow_origins):
        await ws.close(code=1008)  # before accept: the server answers the handshake with 403
        return
    await stream_frames(ws, service.models, service.config, service.pool, service.extras)
