"""Keep the memory a request frees in the process heap instead of giving it back to the OS (glibc).

glibc serves a block above its mmap threshold (dynamic, from 128 KiB) with ``mmap`` and unmaps it on
``free``, and trims the top of a heap once more than twice that threshold is free. A network's forward
allocates and frees tens of activation buffers of 0.1–3 MB, so under those defaults every request starts on
fresh pages: a page fault and a kernel zeroing per 4 KiB touched. ``rtdepth serve speed_synth_indoor
--backend torch --threads 1`` took ~4000 minor page faults per 256×192 request, and 51 ms of CPU per request
against 30 ms for the same forward in ``rtdepth bench`` (ONNX Runtime keeps its own arena and was not
affected); with :func:`keep_freed_memory` 0 faults and 35 ms (``benchmarks/serve_overhead.py`` measures
the service against bench). It fixes the mmap threshold at 32 MiB (the largest glibc accepts on 64-bit) and
the trim threshold at 256 MiB, so a long-running service reuses its pages; the heap stays at its high-water
mark, which a service serving the same model at the same sizes reaches after its first requests anyway.
It is process-wide, so the service's entry points call it (``rtdepth serve``, :class:`~.server.ServerThread`),
never a library function.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

#: glibc ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 * 1024 * 1024  # DEFAULT_MMAP_THRESHOLD_MAX on 64-bit: the largest glibc accepts
TRIM_THRESHOLD = 256 * 1024 * 1024


def keep_freed_memory(mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = TRIM_THRESHOLD) -> bool:
    """Set glibc's mmap and trim thresholds (see the module docstring); ``True`` when both were applied,
    ``False`` on another C library or platform (nothing changes there)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018 - present in glibc only (musl's mallopt does nothing)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, int(mmap_threshold))) and bool(mallopt(M_TRIM_THRESHOLD,
                                                                                  int(trim_threshold)))
