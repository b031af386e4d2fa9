"""Reading an uploaded image from a request: the multipart field ``file`` or the raw body, within the limits.

The body is read as a stream and abandoned as soon as it passes the limit (413), whether or not the client
sent ``Content-Length``; multipart bodies are parsed by Starlette's parser over that bounded stream.
"""

from __future__ import annotations

from typing import AsyncIterator

from fastapi import Request
from starlette.formparsers import MultiPartException, MultiPartParser

from .config import ServeConfig
from .errors import bad_request, too_large
from .images import check_content_type

#: bytes a multipart envelope may add around a file of ``max_upload_bytes``
MULTIPART_OVERHEAD = 16 * 1024

#: the OpenAPI request body of the image endpoints (the handlers read the body themselves)
IMAGE_BODY = {"content": {
    "multipart/form-data": {"schema": {"type": "object", "required": ["file"],
                                       "properties": {"file": {"type": "string", "format": "binary"}}}},
    "image/png": {"schema": {"type": "string", "format": "binary"}},
    "image/jpeg": {"schema": {"type": "string", "format": "binary"}},
    "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
}, "required": True, "description": "the image: a multipart field `file`, or the raw bytes as the body"}


async def _limited(request: Request, limit: int) -> AsyncIterator[bytes]:
    total = 0
    async for chunk in request.stream():
        total += len(chunk)
        if total > limit:
            raise too_large(f"body: upload exceeds the limit of {limit} bytes")
        yield chunk


async def read_upload(request: Request, config: ServeConfig) -> tuple[bytes, str]:
    """The uploaded image bytes and a name for messages; 4xx for a missing, oversize or non-image upload."""
    ctype = request.headers.get("content-type", "")
    multipart = ctype.lower().startswith("multipart/form-data")
    limit = config.max_upload_bytes + (MULTIPART_OVERHEAD if multipart else 0)
    length = request.headers.get("content-length")
    if length is not None:
        try:
            n = int(length)
        except ValueError:
            raise bad_request(f"content-length: not an integer ({length!r})") from None
        if n > limit:
            raise too_large(f"body: {n} bytes exceed the upload limit of {config.max_upload_bytes} bytes")
    if not multipart:
        check_content_type(ctype, "body")
        data = b"".join([c async for c in _limited(request, limit)])
        if not data:
            raise bad_request("body: empty request; send an image as the body or as multipart field 'file'")
        return data, "upload"
    parser = MultiPartParser(request.headers, _limited(request, limit), max_files=1, max_fields=16)
    try:
        form = await parser.parse()
    except MultiPartException as err:
        raise bad_request(f"multipart: {err.message}") from None
    try:
        item = form.get("file")
        if item is None or isinstance(item, str):
            fields = ", ".join(form.keys()) or "none"
            raise bad_request(f"multipart: field 'file' with an image is missing (fields sent: {fields})")
        name = f"file {item.filename!r}" if item.filename else "file"
        check_content_type(item.content_type, name)
        data = await item.read()
        if len(data) > config.max_upload_bytes:
            raise too_large(f"{name}: {len(data)} bytes exceed the upload limit of {config.max_upload_bytes} bytes")
        if not data:
            raise bad_request(f"{name}: empty file (0 bytes)")
        return data, name
    finally:
        await form.close()
