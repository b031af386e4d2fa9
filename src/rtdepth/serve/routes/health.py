"""``GET /healthz``: liveness, the version and the pool's load."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from ... import __version__
from ..deps import Service

router = APIRouter(tags=["service"])


@router.get("/healthz")
async def healthz(service: Service) -> dict[str, Any]:
    """Liveness and the pool's load (requests in flight, running, waiting, served, rejected)."""
    pool = service.pool
    return {"status": "shutting down" if pool.closed else "ok", "version": __version__,
            "models": service.models.names(), "pool": pool.stats()}
