"""The service's routes, one :class:`fastapi.APIRouter` per file (``create_app`` includes them in this order)."""

from . import depth, health, models, page, pointcloud, stream

ROUTERS = (health.router, models.router, depth.router, pointcloud.router, stream.router, page.router)

__all__ = ["ROUTERS"]
