"""The HTTP service and the web page (``rtdepth serve``): FastAPI + uvicorn.

``create_app(models, ServeConfig(...))`` builds the app (:mod:`.app`); :class:`ServerThread` runs it on a
free port in a thread; :func:`serve_forever` runs it in the foreground. Parts: ``config`` (limits),
``images`` (upload checks and decoding), ``encode`` (response bodies), ``models`` (the loaded models),
``pool`` (bounded inference pool), ``extras`` (optional perception/route panels), ``static/`` (the page).
"""

from .app import create_app
from .config import ServeConfig
from .models import ModelSet
from .server import ServerThread, serve_forever

__all__ = ["ModelSet", "ServeConfig", "ServerThread", "create_app", "serve_forever"]
