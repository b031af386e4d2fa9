"""The HTTP service and the web page (``rtdepth serve``): FastAPI + uvicorn.

``create_app(models, ServeConfig(...))`` builds the app (:mod:`.app`); :class:`ServerThread` runs it on a
free port in a thread; :func:`serve_forever` runs it in the foreground. Parts: ``config`` (the settings:
limits, backend, allowed origins), ``routes/`` (one ``APIRouter`` per route file), ``deps`` (their shared
dependencies), ``origin`` (the WebSocket's ``Origin`` check), ``images`` (upload checks and decoding),
``encode`` (response bodies), ``models`` (the loaded models on their runtime), ``pool`` (bounded inference
pool), ``extras`` (perception/route panels), ``static/`` (the page).
"""

from .app import create_app
from .config import ServeConfig
from .models import ModelSet
from .server import ServerThread, serve_forever

__all__ = ["ModelSet", "ServeConfig", "ServerThread", "create_app", "serve_forever"]
