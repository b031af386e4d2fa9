"""Running the app under uvicorn: in the foreground (``rtdepth serve``) or in a thread (tests, benchmarks).

Both first set the process's allocator to keep freed memory (:mod:`.heap`: a served forward otherwise
page-faults on fresh memory every request). uvicorn handles SIGINT/SIGTERM gracefully: it stops accepting
connections, lets requests in flight finish (up to ``ServeConfig.shutdown_timeout`` seconds), closes open
WebSockets with 1012, then runs the app's shutdown, which waits for the inference threads.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import threading
import time
from typing import Any, Iterator

import uvicorn

from .config import ServeConfig
from .heap import keep_freed_memory


def bind_socket(host: str = "127.0.0.1", port: int = 0) -> socket.socket:
    """A listening TCP socket (``port=0``: a free port chosen by the OS, no race with other processes)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as err:
        sock.close()
        raise OSError(f"cannot listen on {host}:{port}: {err.strerror or err}") from None
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


class _Server(uvicorn.Server):
    """uvicorn's server, except that SIGINT/SIGTERM end ``run()`` normally after the graceful shutdown
    (uvicorn re-raises the signal afterwards, which would make ``rtdepth serve`` die by it instead of
    reporting and exiting 0)."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        handled = (signal.SIGINT, signal.SIGTERM)
        original = {sig: signal.signal(sig, self.handle_exit) for sig in handled}
        try:
            yield
        finally:
            for sig, handler in original.items():
                signal.signal(sig, handler)


def make_server(app: Any, config: ServeConfig, log_level: str = "warning") -> uvicorn.Server:
    return _Server(uvicorn.Config(app, log_level=log_level, access_log=log_level in ("info", "debug"),
                                         timeout_graceful_shutdown=config.shutdown_timeout,
                                         ws_max_size=config.max_upload_bytes + 1024, lifespan="on"))


def serve_forever(app: Any, config: ServeConfig, host: str = "127.0.0.1", port: int = 8000,
                  log_level: str = "info") -> None:
    """Serve ``app`` on ``host:port`` until SIGINT/SIGTERM (the process keeps the memory requests free for
    the next ones: :func:`rtdepth.serve.heap.keep_freed_memory`)."""
    keep_freed_memory()
    sock = bind_socket(host, port)
    make_server(app, config, log_level).run(sockets=[sock])


class ServerThread:
    """``with ServerThread(app, config) as url:`` — a real uvicorn server on 127.0.0.1 in a daemon thread."""

    def __init__(self, app: Any, config: ServeConfig | None = None, host: str = "127.0.0.1", port: int = 0):
        self.config = config or getattr(getattr(app, "state", None), "config", None) or ServeConfig()
        self.sock = bind_socket(host, port)
        self.host, self.port = self.sock.getsockname()[:2]
        self.server = make_server(app, self.config)
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True,
                                       name="rtdepth-serve")

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self, timeout: float = 30.0) -> str:
        keep_freed_memory()  # as serve_forever: a process that serves keeps freed memory for the next request
        self.thread.start()
        deadline = time.monotonic() + timeout
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError(f"the server did not start on {self.url}")
            time.sleep(0.02)
        return self.url

    def stop(self, timeout: float = 30.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout)
        self.sock.close()

    def __enter__(self) -> str:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
