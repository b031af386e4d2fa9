"""Which pages may use the service: its own origin, the allow-list, and clients with no ``Origin``.

Browsers let any page open a WebSocket to any address (``ws://127.0.0.1:8000`` included) and send the page's
origin in the ``Origin`` header; CORS does not apply to WebSockets. A page may also POST to any address: a
form post or a ``fetch`` with a multipart body is a CORS "simple request", sent without a preflight — CORS
only keeps the page from reading the answer, the service still decodes the upload and runs the model. Without
a check, every page a user visits could drive the local service (its CPU, its pool). A WebSocket handshake
(:mod:`rtdepth.serve.routes.stream`) or a request with a method other than GET/HEAD/OPTIONS
(:class:`OriginGuard`, around the whole app) is allowed when

- it has no ``Origin`` header (not a browser: a script, ``websockets``, ``curl``), or
- ``Origin``'s ``host[:port]`` equals the request's ``Host`` header (the page the service itself served), or
- ``Origin`` (``scheme://host[:port]``, lower case) is in ``ServeConfig.allow_origins``
  (``rtdepth serve --allow-origin URL``, repeatable).

Everything else is refused with HTTP 403 before the handshake completes or the body is read. Reads (``GET``:
the page, ``/v1/models``, ``/healthz``) stay open: a foreign page cannot read their answers (no CORS headers)
and they change nothing.
"""

from __future__ import annotations

import json
from typing import Any, Iterable
from urllib.parse import urlsplit

#: methods that only read (a foreign page's request with one of these is not checked)
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def origin_allowed(origin: str | None, host: str | None, allow: Iterable[str] = ()) -> bool:
    """Whether a WebSocket handshake with headers ``Origin: origin`` and ``Host: host`` may proceed."""
    if origin is None:
        return True
    text = origin.strip().rstrip("/").lower()
    if text in allow:
        return True
    parts = urlsplit(text)
    return parts.scheme in ("http", "https") and bool(host) and parts.netloc == host.strip().lower()


def refusal(origin: str) -> str:
    """The one-line message of a refused ``Origin``."""
    return (f"origin: a page from {origin!r} may not use this service (allowed: its own page, clients that send "
            f"no Origin, and rtdepth serve --allow-origin URL)")


class OriginGuard:
    """ASGI middleware: an HTTP request whose method is not in :data:`SAFE_METHODS` and whose ``Origin`` is not
    allowed (:func:`origin_allowed`) is answered 403 ``{"detail": ...}`` before the app sees it — nothing is
    read, admitted to the pool or predicted. WebSockets and reads pass through."""

    def __init__(self, app: Any, allow: Iterable[str] = ()) -> None:
        self.app, self.allow = app, tuple(allow)

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] == "http" and scope["method"] not in SAFE_METHODS:
            headers = dict(scope["headers"])  # lower-case names (ASGI)
            origin = headers.get(b"origin")
            if origin is not None:
                text = origin.decode("latin-1")
                host = headers.get(b"host")
                if not origin_allowed(text, None if host is None else host.decode("latin-1"), self.allow):
                    body = json.dumps({"detail": refusal(text)}).encode()
                    await send({"type": "http.response.start", "status": 403,
                                "headers": [(b"content-type", b"application/json"),
                                            (b"content-length", str(len(body)).encode())]})
                    await send({"type": "http.response.body", "body": body})
                    return
        await self.app(scope, receive, send)
