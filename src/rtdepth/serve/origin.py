"""Which pages may open the WebSocket: the service's own origin, the allow-list, and clients with no ``Origin``.

Browsers let any page open a WebSocket to any address (``ws://127.0.0.1:8000`` included) and send the page's
origin in the ``Origin`` header; CORS does not apply to WebSockets. Without a check, every page a user visits
could drive the local service. A connection is allowed when

- it has no ``Origin`` header (not a browser: a script, ``websockets``, ``curl``), or
- ``Origin``'s ``host[:port]`` equals the request's ``Host`` header (the page the service itself served), or
- ``Origin`` (``scheme://host[:port]``, lower case) is in ``ServeConfig.allow_origins``
  (``rtdepth serve --allow-origin URL``, repeatable).

Everything else is refused before the handshake completes (HTTP 403).
"""

from __future__ import annotations

from typing import Iterable
from urllib.parse import urlsplit


def origin_allowed(origin: str | None, host: str | None, allow: Iterable[str] = ()) -> bool:
    """Whether a WebSocket handshake with headers ``Origin: origin`` and ``Host: host`` may proceed."""
    if origin is None:
        return True
    text = origin.strip().rstrip("/").lower()
    if text in allow:
        return True
    parts = urlsplit(text)
    return parts.scheme in ("http", "https") and bool(host) and parts.netloc == host.strip().lower()
