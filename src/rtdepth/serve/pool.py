"""A bounded inference pool: ``workers`` threads, at most ``workers + queue`` requests admitted at once.

Admission happens before a request body is read, so the memory a burst can take is bounded by
``capacity × max_upload_bytes`` (plus the decoded images of the requests running); a request beyond the
capacity is answered 503 with ``Retry-After`` immediately instead of piling up. Inference runs in the
threads (PyTorch and ONNX Runtime release the GIL), so the event loop keeps serving ``/healthz`` and the
page while the pool is busy.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, AsyncIterator, Callable

from .errors import ServeError


class InferencePool:
    def __init__(self, workers: int, queue: int):
        self.workers, self.capacity = int(workers), int(workers) + int(queue)
        self._executor = ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="rtdepth-infer")
        self._lock = threading.Lock()
        self.admitted = 0
        self.running = 0
        self.served = 0
        self.rejected = 0
        self.closed = False

    @contextlib.asynccontextmanager
    async def admit(self) -> AsyncIterator[None]:
        """Hold one of the ``capacity`` slots; 503 when all are taken or the service is shutting down."""
        if self.closed:
            raise ServeError(503, "the service is shutting down", {"Retry-After": "5"})
        if self.admitted >= self.capacity:
            self.rejected += 1
            raise ServeError(503, f"busy: {self.admitted} requests in flight (capacity {self.capacity}); retry later",
                             {"Retry-After": "1"})
        self.admitted += 1
        try:
            yield
        finally:
            self.admitted -= 1

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` on a worker thread and await its result (exceptions propagate)."""
        def call() -> Any:
            with self._lock:
                self.running += 1
            try:
                return fn(*args)
            finally:
                with self._lock:
                    self.running -= 1
                    self.served += 1

        return await asyncio.get_running_loop().run_in_executor(self._executor, call)

    def stats(self) -> dict[str, int]:
        return {"workers": self.workers, "capacity": self.capacity, "in_flight": self.admitted,
                "running": self.running, "waiting": max(self.admitted - self.running, 0),
                "served": self.served, "rejected": self.rejected}

    def shutdown(self) -> None:
        """Refuse new work and wait for the jobs already running."""
        self.closed = True
        self._executor.shutdown(wait=True)
