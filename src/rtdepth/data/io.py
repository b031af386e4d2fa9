"""The one image reader and the one depth reader/writer, shared by every reader and command.

Errors name the file and what was wrong (missing, unreadable/truncated, wrong dtype or channel count).
Colour images that are not 8-bit RGB (RGBA, gray, 16-bit) are converted, with a notice once per kind per run.

**One pixel limit** for every reader (commands, datasets, the service): an image or video frame larger than
:func:`pixel_limit` — 16,777,216 pixels and 8192 per side unless ``RTDEPTH_MAX_PIXELS`` / ``RTDEPTH_MAX_SIDE``
say otherwise — is refused from its header, before any pixel is decoded (a 388 KB PNG can expand to 1.2 GB),
and so is one under :data:`MIN_SIDE` pixels per side. Library chatter (libjpeg's "Premature end of JPEG file",
FFmpeg's "moov atom not found") is kept off stderr: the reader's own error says it in one line.
"""

from __future__ import annotations

import logging
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # read when cv2 loads
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET; read when the first video opens

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from ..utils import write_bytes_atomic  # noqa: E402

PathLike = str | os.PathLike
log = logging.getLogger(__name__)


class DataError(ValueError):
    """A data file is missing or malformed; the message names the file."""


def _check_exists(path: Path) -> None:
    if not path.is_file():
        raise DataError(f"{path}: file not found")


#: the smallest side an image may have (the quality estimators and degradations work on 8×8 blocks)
MIN_SIDE = 8
DEFAULT_MAX_PIXELS = 4096 * 4096
DEFAULT_MAX_SIDE = 8192


class ImageTooLarge(DataError):
    """An image above the pixel limit; the message names the file, its size and the configured limit."""


@dataclass(frozen=True)
class PixelLimit:
    """The largest image any reader decodes: ``max_pixels`` in all and ``max_side`` per side."""

    max_pixels: int = DEFAULT_MAX_PIXELS
    max_side: int = DEFAULT_MAX_SIDE

    def check(self, width: int, height: int, what: object = "image") -> None:
        """:class:`ImageTooLarge` above the limit."""
        if width > self.max_side or height > self.max_side or width * height > self.max_pixels:
            raise ImageTooLarge(f"{what}: image is {width}x{height} = {width * height} pixels; the limit is "
                                f"{self.max_pixels} pixels and {self.max_side} per side (RTDEPTH_MAX_PIXELS, "
                                f"RTDEPTH_MAX_SIDE)")


def check_min_side(width: int, height: int, what: object = "image") -> None:
    """:class:`DataError` for an image under :data:`MIN_SIDE` pixels per side (the one rule of the quality
    commands — ``degrade``, ``assess``, ``restore``, ``perceive`` — whose estimators work on 8×8 blocks)."""
    if width < MIN_SIDE or height < MIN_SIDE:
        raise DataError(f"{what}: image is {width}x{height}; images must be at least {MIN_SIDE}x{MIN_SIDE} pixels")


def _env_int(name: str, default: int) -> int:
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise ValueError(f"{name} must be a positive integer, got {text!r}") from None
    if value < 1:
        raise ValueError(f"{name} must be a positive integer, got {text!r}")
    return value


def pixel_limit() -> PixelLimit:
    """The configured limit: ``RTDEPTH_MAX_PIXELS`` and ``RTDEPTH_MAX_SIDE`` from the environment, else the
    defaults (the service's :class:`~rtdepth.serve.config.ServeConfig` defaults are the same numbers)."""
    return PixelLimit(_env_int("RTDEPTH_MAX_PIXELS", DEFAULT_MAX_PIXELS),
                      _env_int("RTDEPTH_MAX_SIDE", DEFAULT_MAX_SIDE))


def header_size(path: PathLike) -> tuple[int, int] | None:
    """``(width, height)`` from the image file's header (Pillow, no pixels decoded), or ``None`` when Pillow
    cannot read the header (OpenCV then decides whether it is an image at all)."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None  # the limit is ours, not Pillow's
            try:
                with Image.open(path) as im:
                    return int(im.size[0]), int(im.size[1])
            finally:
                Image.MAX_IMAGE_PIXELS = saved
    except Exception:  # noqa: BLE001 - any header Pillow cannot parse: leave the verdict to the decoder
        return None


def check_image_file(path: PathLike, limit: PixelLimit | None = None) -> None:
    """Refuse ``path`` from its header when it is above ``limit`` (default :func:`pixel_limit`)."""
    size = header_size(path)
    if size is not None:
        (limit or pixel_limit()).check(size[0], size[1], path)


def _check_jpeg_complete(path: Path) -> None:
    """OpenCV decodes a truncated JPEG without failing (grey rows, a libjpeg warning): refuse a JPEG whose
    last KiB holds no end-of-image marker ``FF D9`` (the marker cannot occur inside entropy-coded data)."""
    with open(path, "rb") as f:
        head = f.read(2)
        f.seek(0, os.SEEK_END)
        f.seek(max(0, f.tell() - 1024))
        _check_jpeg_ends(head, f.read(), path)


def _check_jpeg_ends(head: bytes, tail: bytes, name: PathLike) -> None:
    """The check of :func:`_check_jpeg_complete` on a file's first 2 bytes and last KiB."""
    if head == b"\xff\xd8" and b"\xff\xd9" not in tail:
        raise DataError(f"{name}: truncated JPEG (no end-of-image marker)")


#: what :func:`to_rgb8` did to an image that was not 8-bit RGB, by kind (the notice said once per run)
CONVERSIONS = {
    "rgba": "RGBA image converted to RGB: alpha composited over black (opaque pixels unchanged)",
    "gray": "grayscale image converted to RGB: the gray channel replicated",
    "gray_alpha": "grayscale+alpha image converted to RGB: alpha composited over black, gray replicated",
    "16bit": "16-bit image converted to 8-bit: round(value / 257)",
}
_said: set[str] = set()


def to_rgb8(img: np.ndarray, path: PathLike = "image") -> tuple[np.ndarray, list[str]]:
    """Convert a decoded OpenCV image (BGR order) to uint8 RGB ``[H,W,3]``; returns ``(rgb, conversions)``.

    Accepted: 8-bit or 16-bit with 1 (gray), 2 (gray+alpha), 3 (BGR) or 4 (BGRA) channels. 16-bit values
    map to 8-bit by ``round(v / 257)`` (65535 → 255); alpha ``a`` composites over black, ``c · a / max``;
    gray is replicated. Refused, with a :class:`DataError` naming ``path``: other dtypes (float, int32) and
    **single-channel 16-bit** images, which are depth maps or id masks far more often than photographs.
    """
    if img.dtype not in (np.uint8, np.uint16):
        raise DataError(f"{path}: RGB image must be 8-bit or 16-bit, got {img.dtype}")
    channels = 1 if img.ndim == 2 else img.shape[2]
    if channels not in (1, 2, 3, 4):
        raise DataError(f"{path}: RGB image must have 1 to 4 channels, got {channels}")
    if img.dtype == np.uint16 and channels == 1:
        raise DataError(f"{path}: single-channel 16-bit image (a depth map or id mask?), not a colour image")
    done: list[str] = []
    x = img.reshape(img.shape[0], img.shape[1], channels)
    full = 255.0 if img.dtype == np.uint8 else 65535.0
    if channels in (2, 4):
        alpha = x[..., -1:].astype(np.float32)
        x = x[..., :-1].astype(np.float32) * (alpha / full)
        done.append("rgba" if channels == 4 else "gray_alpha")
    if img.dtype == np.uint16:
        x = np.round(np.asarray(x, np.float32) / 257.0)
        done.append("16bit")
    elif x.dtype != np.uint8:
        x = np.round(x)
    x = np.clip(x, 0, 255).astype(np.uint8) if x.dtype != np.uint8 else x
    if x.shape[2] == 1:
        if channels == 1:
            done.append("gray")
        return np.repeat(x, 3, axis=2), done
    return cv2.cvtColor(np.ascontiguousarray(x), cv2.COLOR_BGR2RGB), done


def say_conversions(path: PathLike, conversions: list[str]) -> None:
    """Log each kind of conversion the first time it happens in this process (one notice per kind per run)."""
    for kind in conversions:
        if kind not in _said:
            _said.add(kind)
            log.warning("note: %s: %s (said once; later images are converted the same way)", path,
                        CONVERSIONS[kind])


def reset_conversion_notices() -> None:
    """Forget which conversions were announced (a new run in the same process announces them again)."""
    _said.clear()


def read_rgb(path: PathLike, limit: PixelLimit | None = None) -> np.ndarray:
    """Read an image as uint8 ``[H,W,3]`` RGB. RGBA, grayscale and 16-bit images are converted by
    :func:`to_rgb8` (a notice the first time each kind occurs); what cannot be a photograph is refused, and so
    is an image outside ``limit`` (default :func:`pixel_limit`), from its header before decoding."""
    path = Path(path)
    _check_exists(path)
    check_image_file(path, limit)
    _check_jpeg_complete(path)  # before decoding: libjpeg would print its own warning on stderr
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"{path}: cannot decode image (truncated or not an image)")
    (limit or pixel_limit()).check(img.shape[1], img.shape[0], path)  # formats Pillow could not read
    rgb, conversions = to_rgb8(img, path)
    say_conversions(path, conversions)
    return rgb


def decode_rgb(data: bytes, name: str = "image") -> np.ndarray:
    """:func:`read_rgb` for an encoded image in memory (an upload): the same decoder, checks and conversions,
    messages naming ``name``."""
    _check_jpeg_ends(data[:2], data[-1024:], name)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    if img is None:
        raise DataError(f"{name}: cannot decode image (truncated or not an image)")
    rgb, conversions = to_rgb8(img, name)
    say_conversions(name, conversions)
    return rgb


def _check_scale(depth_scale: float) -> float:
    scale = float(depth_scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"depth_scale (PNG value per metre) must be a positive number, got {depth_scale!r}")
    return scale


def read_depth_png(path: PathLike, depth_scale: float) -> np.ndarray:
    """Read a single-channel uint16 depth PNG as float32 metres = value / ``depth_scale`` (0 stays 0)."""
    depth_scale = _check_scale(depth_scale)
    raw = read_uint16_png(path, what="depth")
    return raw.astype(np.float32) / np.float32(depth_scale)


def read_uint16_png(path: PathLike, what: str = "image") -> np.ndarray:
    """Read a single-channel 16-bit PNG (depth, instance ids) as uint16 ``[H,W]``."""
    return _read_single_channel(path, what, (np.uint16,))


def read_id_png(path: PathLike, what: str = "instance mask") -> np.ndarray:
    """Read a single-channel uint8 or uint16 id PNG (instance masks, 0 = background) as int32 ``[H,W]``."""
    return _read_single_channel(path, what, (np.uint8, np.uint16), missing=f"{what} not found").astype(np.int32)


def _read_single_channel(path: PathLike, what: str, dtypes: tuple[type, ...], missing: str = "file not found"
                         ) -> np.ndarray:
    """Decode a single-channel PNG of one of ``dtypes``; errors name the file and ``what`` it should hold."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: {missing}")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"{path}: cannot decode {what} PNG (truncated or not an image)")
    if img.ndim != 2:
        raise DataError(f"{path}: {what} PNG must be single-channel, got {img.shape[2]} channels")
    if img.dtype not in dtypes:
        want = " or ".join(np.dtype(d).name for d in dtypes)
        raise DataError(f"{path}: {what} PNG must be {want}, got {img.dtype}")
    return img


def depth_to_uint16(depth: np.ndarray, depth_scale: float) -> np.ndarray:
    """Encode metres as uint16 ``round(depth * scale)``; invalid (<=0, NaN, inf) → 0; saturates at 65535."""
    depth_scale = _check_scale(depth_scale)
    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    out = np.zeros(depth.shape, dtype=np.uint16)
    out[valid] = np.clip(np.round(depth[valid] * depth_scale), 1, 65535).astype(np.uint16)
    return out


def write_depth_png(path: PathLike, depth: np.ndarray, depth_scale: float) -> None:
    """Write metres as a uint16 PNG (value = metres × ``depth_scale``), atomically."""
    write_uint16_png(path, depth_to_uint16(depth, depth_scale))


def write_uint16_png(path: PathLike, img: np.ndarray) -> None:
    """Write a uint16 ``[H,W]`` array as a PNG, atomically."""
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ValueError(f"write_uint16_png expects uint16 [H,W], got {img.dtype} {img.shape}")
    _imwrite(path, img)


def _imwrite(path: PathLike, img: np.ndarray) -> None:
    """Encode ``img`` by ``path``'s extension and write it atomically; a full disk is an ``OSError`` with
    its errno (``ENOSPC``), not a silent ``False`` as from ``cv2.imwrite``."""
    path = Path(path)
    ok, buf = cv2.imencode(path.suffix or ".png", img)
    if not ok:
        raise DataError(f"{path}: cannot encode the image as {path.suffix or '.png'}")
    write_bytes_atomic(path, buf.tobytes())


def write_rgb(path: PathLike, rgb: np.ndarray) -> None:
    """Write uint8 ``[H,W,3]`` RGB to PNG/JPEG (by extension), atomically."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"write_rgb expects uint8 [H,W,3], got {rgb.dtype} {rgb.shape}")
    _imwrite(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
