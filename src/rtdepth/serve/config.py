"""The service's settings in one object, validated once (``rtdepth serve`` options map onto these fields)."""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

from ..data.io import DEFAULT_MAX_PIXELS, DEFAULT_MAX_SIDE

#: the runtimes a service can run its models on (``auto``: as ``rtdepth predict --backend auto``)
BACKENDS = ("auto", "torch", "onnxruntime", "openvino")


def normalise_origin(origin: str) -> str:
    """``scheme://host[:port]`` in lower case (what a browser sends as ``Origin``); ``ValueError`` otherwise."""
    text = str(origin).strip().rstrip("/")
    parts = urlsplit(text)
    if parts.scheme not in ("http", "https") or not parts.netloc or parts.path or parts.query:
        raise ValueError(f"allow_origins: {origin!r} is not an origin (scheme://host[:port], e.g. "
                         f"http://localhost:3000)")
    return f"{parts.scheme}://{parts.netloc}".lower()


@dataclass(frozen=True)
class ServeConfig:
    """Limits of one service.

    - ``max_upload_bytes``: largest request body (an image upload, a WebSocket frame) → else 413;
    - ``max_pixels`` / ``max_side``: largest decoded image (read from the file header before decoding, so a
      small file that expands to a huge image is refused without allocating it) → else 413;
    - ``workers``: inference threads; ``queue``: requests that may wait for a worker. Beyond
      ``workers + queue`` requests in flight the service answers 503 with ``Retry-After`` at once, so a burst
      queues up to a bound instead of exhausting memory;
    - ``upload_timeout``: seconds a client may take to send its body (a slow or stalled upload holds a slot of
      the pool, so it is cut off with 408);
    - ``max_points``: points per point cloud (the depth map is strided to fit);
    - ``shutdown_timeout``: seconds uvicorn waits for requests in flight on SIGINT/SIGTERM;
    - ``backend``: the runtime the models run on — ``None`` keeps each model's own (a PyTorch folder runs
      eager, an ONNX file on ONNX Runtime), else one of :data:`BACKENDS` (:func:`rtdepth.deploy.auto.open_model`,
      ``auto`` picks the fastest installed runtime within 1 % of fp32); ``precision`` and ``threads`` go with
      it (``threads``: intra-op threads per model, None: the runtime's default);
    - ``allow_origins``: origins (``scheme://host[:port]``) whose pages may open the WebSocket besides the
      service's own; a browser connection from any other ``Origin`` is refused (clients that send no
      ``Origin``, i.e. not a browser, are let in).
    """

    max_upload_bytes: int = 20 * 1024 * 1024
    max_pixels: int = DEFAULT_MAX_PIXELS  # the one pixel limit of every reader (rtdepth.data.io.pixel_limit)
    max_side: int = DEFAULT_MAX_SIDE
    workers: int = 1
    queue: int = 32
    max_points: int = 2_000_000
    upload_timeout: float = 30.0
    shutdown_timeout: float = 10.0
    backend: str | None = None
    precision: str | None = None
    threads: int | None = None
    allow_origins: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("max_upload_bytes", "max_pixels", "max_side", "workers", "max_points"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not isinstance(self.queue, int) or self.queue < 0:
            raise ValueError(f"queue must be an integer >= 0, got {self.queue!r}")
        if not self.upload_timeout > 0:
            raise ValueError(f"upload_timeout must be > 0 seconds, got {self.upload_timeout!r}")
        if not self.shutdown_timeout >= 0:
            raise ValueError(f"shutdown_timeout must be >= 0 seconds, got {self.shutdown_timeout!r}")
        if self.backend is not None and self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.precision is not None and self.backend is None:
            raise ValueError("precision goes with a backend (torch, onnxruntime, openvino)")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"threads must be a positive integer, got {self.threads!r}")
        origins = (self.allow_origins,) if isinstance(self.allow_origins, str) else self.allow_origins
        object.__setattr__(self, "allow_origins", tuple(normalise_origin(o) for o in origins))

    @property
    def capacity(self) -> int:
        """Requests admitted at once (running + waiting)."""
        return self.workers + self.queue
