"""Overlap I/O with inference: a prefetch thread that decodes ahead and a writer thread that writes behind.

Both use bounded queues (at most ``depth`` items wait, so memory stays bounded), keep order (one producer
thread, one writer thread, FIFO queues) and propagate errors:

- :func:`prefetch` runs an iterator in a thread; an exception raised there is re-raised by the consumer
  at the position where it happened (items produced before it are delivered first);
- :class:`AsyncWriter` calls ``fn(item)`` in a thread, in submission order; an exception raised there is
  re-raised by the next :meth:`~AsyncWriter.submit` or by :meth:`~AsyncWriter.close`, and later items
  are dropped rather than written after a failure.

Decoding (OpenCV), PNG encoding and PyTorch kernels release the GIL, so the threads run truly in parallel.
"""

from __future__ import annotations

import queue
import threading
from typing import Callable, Generic, Iterable, Iterator, TypeVar

T = TypeVar("T")

_END = object()
_POLL_S = 0.05


class _Raised:
    def __init__(self, err: BaseException) -> None:
        self.err = err


def prefetch(items: Iterable[T], depth: int = 8, name: str = "rtdepth-prefetch") -> Iterator[T]:
    """Yield the items of ``items`` in order while a thread produces up to ``depth`` of them ahead.

    Closing the returned generator early (``break``, an exception in the consumer) stops the thread after
    the item it is producing; the iterator's own ``close`` then runs in that thread (releasing files).
    """
    if depth < 1:
        raise ValueError(f"prefetch depth must be >= 1, got {depth}")
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(obj: object) -> bool:
        while not stop.is_set():
            try:
                q.put(obj, timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        it = iter(items)
        try:
            for item in it:
                if not put(item):
                    return
            put(_END)
        except BaseException as err:  # noqa: BLE001 - handed to the consumer, which re-raises it
            put(_Raised(err))
        finally:
            close = getattr(it, "close", None)
            if callable(close):
                close()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    try:
        while True:
            obj = q.get()
            if obj is _END:
                return
            if isinstance(obj, _Raised):
                raise obj.err
            yield obj  # type: ignore[misc]
    finally:
        stop.set()
        thread.join()


class AsyncWriter(Generic[T]):
    """Run ``fn(item)`` for each submitted item in one background thread, in order (see the module doc).

    Use as a context manager: leaving the block waits for every submitted item to be written (also when
    the block raised, so that finished work is kept) and re-raises the writer's error, if any.
    """

    def __init__(self, fn: Callable[[T], None], depth: int = 8, name: str = "rtdepth-writer") -> None:
        if depth < 1:
            raise ValueError(f"writer depth must be >= 1, got {depth}")
        self._fn = fn
        self._q: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None  # not yet re-raised
        self._failed = threading.Event()  # stays set: nothing is written after a failure
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is _END:
                return
            if self._failed.is_set():
                continue  # drain: nothing is written after a failure
            try:
                self._fn(item)
            except BaseException as err:  # noqa: BLE001 - re-raised in the submitting thread
                self._error = err
                self._failed.set()

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def submit(self, item: T) -> None:
        """Queue ``item`` (blocks while ``depth`` items wait); raises the writer's earlier error, if any."""
        if self._closed:
            raise RuntimeError("AsyncWriter.submit after close")
        if self._failed.is_set() and self._error is None:
            raise RuntimeError("AsyncWriter.submit after the writer failed")
        while True:
            self._raise_if_failed()
            try:
                self._q.put(item, timeout=_POLL_S)
                return
            except queue.Full:
                continue

    def close(self) -> None:
        """Wait until every submitted item is written; re-raise the writer's error, if any."""
        if not self._closed:
            self._closed = True
            self._q.put(_END)
            self._thread.join()
        self._raise_if_failed()

    def __enter__(self) -> "AsyncWriter[T]":
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
            return
        try:
            self.close()
        except BaseException:  # noqa: BLE001 - the block's own exception is the one to report
            pass
