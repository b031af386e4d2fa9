"""``GET /v1/models`` (the models, their runtimes, the panels, the limits) and ``GET /v1/colormaps``."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter

from ... import __version__
from ...engine.colormap import COLORMAPS, apply_colormap
from ...engine.temporal import TEMPORAL_MODES
from ..deps import Service

router = APIRouter(tags=["models"])


@router.get("/v1/models")
async def list_models(service: Service) -> dict[str, Any]:
    """The models this service holds (the first is the default; ``source`` is a shipped name or a file/folder
    name, never a server path), the runtime each runs on, the optional panels and the limits."""
    models, config, extras = service.models, service.config, service.extras
    return {"models": models.describe(), "default": models.default, "capabilities": extras.capabilities(),
            "temporal_modes": list(TEMPORAL_MODES), "version": __version__,
            "limits": {"max_upload_bytes": config.max_upload_bytes, "max_pixels": config.max_pixels,
                       "max_side": config.max_side, "max_points": config.max_points}}


@router.get("/v1/colormaps")
async def colormaps() -> dict[str, Any]:
    """The 256-entry RGB tables of the colour maps (index 0 = far end, 255 = near end)."""
    t = np.linspace(0.0, 1.0, 256)[None, :]
    return {name: apply_colormap(t, name)[0].tolist() for name in COLORMAPS}
