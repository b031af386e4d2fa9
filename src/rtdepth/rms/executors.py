"""Where trials run: in this process, in a local spawn process pool, or on a Ray cluster.

Every executor has the same small protocol: ``submit(fn, *args) -> concurrent.futures.Future``,
``shutdown()``, a ``name`` and a ``slots`` count (how many trials it runs at once), and works as a context
manager. ``fn`` must be a module-level function (picklable by reference) and its arguments plain data,
since the pool and Ray ship them to other processes or machines.

* :class:`LocalExecutor` runs each trial when it is submitted, in the caller's process (the result or the
  exception is stored in an already-finished future).
* :class:`ProcessExecutor` is a ``ProcessPoolExecutor`` with the ``spawn`` start method (no forked torch or
  OpenMP state); each worker sets ``torch.set_num_threads(threads)`` once.
* :class:`RayExecutor` sends each trial to a Ray cluster (``address=None`` starts a local one) as a task
  asking for ``threads`` CPUs. Ray is an optional extra (``pip install 'rtdepth[ray]'``), imported only
  here. On a multi-machine cluster the search folder must be on storage every node sees (the trials write
  their models and artifacts there).

Latency is never measured through an executor: the driver benchmarks one trial at a time itself, after the
training trials of a step have finished, so that parallel training cannot distort it.
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Callable

__all__ = ["Executor", "LocalExecutor", "ProcessExecutor", "RayExecutor", "make_executor", "EXECUTORS"]

EXECUTORS = ("local", "process", "ray")


class Executor:
    """Base protocol (see the module docstring)."""

    name = "base"
    slots = 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        raise TypeError(f"{type(self).__name__} does not implement submit()")

    def shutdown(self) -> None:
        """Release workers (a no-op for the local executor)."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.shutdown()


class LocalExecutor(Executor):
    """Run each trial in this process, immediately and one at a time."""

    name = "local"

    def __init__(self, threads: int | None = None) -> None:
        self.threads = threads

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        fut: Future = Future()
        fut.set_running_or_notify_cancel()
        prev = None
        if self.threads is not None:
            import torch

            prev = torch.get_num_threads()
            torch.set_num_threads(self.threads)
        try:
            fut.set_result(fn(*args))
        except BaseException as err:  # noqa: BLE001 - delivered through the future, as a pool would
            if isinstance(err, (KeyboardInterrupt, SystemExit)):
                raise
            fut.set_exception(err)
        finally:
            if prev is not None:
                import torch

                torch.set_num_threads(prev)
        return fut


def _init_worker(threads: int) -> None:
    """Process-pool initializer: one thread count per worker, set once."""
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    import torch

    torch.set_num_threads(threads)


class ProcessExecutor(Executor):
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes, each using ``threads`` torch threads."""

    name = "process"

    def __init__(self, workers: int | None = None, threads: int = 1) -> None:
        import multiprocessing

        if workers is None:
            workers = max(1, (os.cpu_count() or 1) // max(1, threads))
        if workers < 1 or threads < 1:
            raise ValueError(f"ProcessExecutor needs workers >= 1 and threads >= 1, got {workers} and {threads}")
        self.slots = int(workers)
        self.threads = int(threads)
        self._pool = ProcessPoolExecutor(max_workers=self.slots, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_init_worker, initargs=(self.threads,))

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        return self._pool.submit(fn, *args)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def _ray_call(fn: Callable[..., Any], threads: int, *args: Any) -> Any:
    """The body of a Ray task: set the thread count of this worker, then run ``fn``."""
    import torch

    torch.set_num_threads(threads)
    return fn(*args)


class RayExecutor(Executor):
    """Run trials as Ray tasks on the cluster at ``address`` (``None``: start or join a local Ray instance).

    ``workers`` caps how many trials the driver keeps in flight (default: the cluster's CPUs / ``threads``).
    ``ray_module`` lets tests pass a stand-in with Ray's interface (``init``, ``remote``, ``shutdown``,
    ``cluster_resources``, ``is_initialized``)."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None, threads: int = 1,
                 ray_module: Any = None, **init_options: Any) -> None:
        ray = ray_module if ray_module is not None else _import_ray()
        self._ray = ray
        self.threads = int(threads)
        self._started = False
        if not ray.is_initialized():
            opts = {"ignore_reinit_error": True, "include_dashboard": False, "log_to_driver": False}
            opts.update(init_options)
            ray.init(address=address, **opts)
            self._started = True
        if workers is None:
            cpus = int(ray.cluster_resources().get("CPU", 1))
            workers = max(1, cpus // max(1, self.threads))
        self.slots = int(workers)
        self._remote = ray.remote(num_cpus=self.threads)(_ray_call)

    def submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        ref = self._remote.remote(fn, self.threads, *args)
        return ref.future()

    def shutdown(self) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as err:
        raise ImportError("executor 'ray' needs Ray: pip install 'rtdepth[ray]' (or pip install ray); "
                          "use --executor local or process without it") from err
    return ray


def make_executor(kind: str, *, workers: int | None = None, threads: int | None = None,
                  address: str | None = None) -> Executor:
    """Build the executor named ``kind`` (``local``, ``process`` or ``ray``); ``threads=None`` keeps the current
    torch thread count for ``local`` and means 1 per trial for ``process`` and ``ray``."""
    if kind not in EXECUTORS:
        raise ValueError(f"unknown executor {kind!r}; choose one of {list(EXECUTORS)}")
    if address is not None and kind != "ray":
        raise ValueError("an address applies to the ray executor only")
    if kind == "local":
        return LocalExecutor(threads=threads)
    if kind == "process":
        return ProcessExecutor(workers=workers, threads=threads or 1)
    return RayExecutor(address=address, workers=workers, threads=threads or 1)
