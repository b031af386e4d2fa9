"""Client errors of the service: one exception carrying the HTTP status and a message that names the field."""

from __future__ import annotations


class ServeError(Exception):
    """A request the service refuses: ``status`` (4xx, or 503 when busy) and a one-line ``message``."""

    def __init__(self, status: int, message: str, headers: dict[str, str] | None = None):
        super().__init__(message)
        self.status = int(status)
        self.message = message
        self.headers = headers or {}


def bad_request(message: str) -> ServeError:
    return ServeError(400, message)


def too_large(message: str) -> ServeError:
    return ServeError(413, message)


def unsupported_type(message: str) -> ServeError:
    return ServeError(415, message)
