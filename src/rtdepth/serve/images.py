"""Uploaded bytes → RGB: header check (format, size limits) first, then the one image reader of rtdepth.

The header is read with Pillow without decoding pixels, so a file that would expand to more than
``max_pixels`` is refused before any allocation; the pixels are then decoded in memory by
:func:`rtdepth.data.io.decode_rgb` (:func:`~rtdepth.data.io.read_rgb`'s decoder, checks and conversions, for
bytes: no temporary file), its messages naming the upload.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
from PIL import Image, UnidentifiedImageError

from ..data.io import DataError, ImageTooLarge, PixelLimit, decode_rgb
from .config import ServeConfig
from .errors import bad_request, too_large, unsupported_type

#: content types accepted for a raw (non-multipart) body or a multipart file part
IMAGE_TYPES = ("image/png", "image/jpeg", "image/jpg", "image/bmp", "image/x-ms-bmp", "image/tiff", "image/webp",
               "image/x-portable-pixmap", "application/octet-stream")
#: formats whose headers Pillow reads and whose pixels OpenCV decodes
FORMATS = ("PNG", "JPEG", "BMP", "TIFF", "WEBP", "PPM")


def check_content_type(content_type: str | None, what: str) -> None:
    """415 unless ``content_type`` (its media type, parameters ignored) is an image type or octet-stream."""
    if not content_type:
        return
    media = content_type.split(";", 1)[0].strip().lower()
    if media not in IMAGE_TYPES:
        raise unsupported_type(f"{what}: content type {media!r} is not an image; send one of "
                               f"{', '.join(IMAGE_TYPES)} (or multipart/form-data with a 'file' field)")


def probe(data: bytes, name: str, config: ServeConfig) -> tuple[str, int, int]:
    """``(format, width, height)`` from the header; 400 for non-images, 413 above the size limits."""
    if not data:
        raise bad_request(f"{name}: empty upload (0 bytes)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as im:
                fmt, (w, h) = im.format or "?", im.size
    except Image.DecompressionBombError:  # Pillow's own guard (above 2 × 89 Mpx): say it with our limit
        raise too_large(f"{name}: image too large: more than {config.max_pixels} pixels (the limit; "
                        f"{config.max_side} per side)") from None
    except UnidentifiedImageError:
        raise bad_request(f"{name}: not a decodable image (unknown format or corrupt header); "
                          f"send {', '.join(FORMATS)}") from None
    except (OSError, ValueError, SyntaxError) as err:
        raise bad_request(f"{name}: corrupt image header ({err}); send {', '.join(FORMATS)}") from None
    if fmt not in FORMATS:
        raise unsupported_type(f"{name}: image format {fmt} is not supported; send {', '.join(FORMATS)}")
    if w < 1 or h < 1:
        raise bad_request(f"{name}: image has no pixels ({w}x{h})")
    try:  # the one pixel limit of every reader, at the service's configured size
        PixelLimit(config.max_pixels, config.max_side).check(w, h, name)
    except ImageTooLarge as err:
        raise too_large(str(err).replace(" (RTDEPTH_MAX_PIXELS, RTDEPTH_MAX_SIDE)", " (rtdepth serve --max-pixels)")
                        ) from None
    return fmt, w, h


def decode_image(data: bytes, name: str, config: ServeConfig) -> np.ndarray:
    """uint8 RGB ``[H,W,3]`` of an uploaded image, or a 4xx :class:`ServeError` naming ``name``."""
    _, w, h = probe(data, name, config)
    try:
        rgb = decode_rgb(data, name)
    except DataError as err:
        raise bad_request(str(err)) from None
    if rgb.shape[:2] != (h, w):
        raise bad_request(f"{name}: decoded size {rgb.shape[1]}x{rgb.shape[0]} differs from the header's {w}x{h}")
    return rgb
