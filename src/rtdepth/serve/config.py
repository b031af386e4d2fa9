"""The service's limits and pool sizes, validated once (``rtdepth serve`` options map onto these fields)."""

from __future__ import annotations

from dataclasses import dataclass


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
    - ``shutdown_timeout``: seconds uvicorn waits for requests in flight on SIGINT/SIGTERM.
    """

    max_upload_bytes: int = 20 * 1024 * 1024
    max_pixels: int = 4096 * 4096
    max_side: int = 8192
    workers: int = 1
    queue: int = 32
    max_points: int = 2_000_000
    upload_timeout: float = 30.0
    shutdown_timeout: float = 10.0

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

    @property
    def capacity(self) -> int:
        """Requests admitted at once (running + waiting)."""
        return self.workers + self.queue
